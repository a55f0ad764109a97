"""Shared fixtures."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session")
def ray_local():
    """A local Ray of 2 CPUs for the tests that run Ray tasks or Tune trials:
    started once per test session, advertised on the loopback address, no
    dashboard, no usage report; shut down at the end. Skips where Ray is absent."""
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'evgym[ray]')")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = not ray.is_initialized()
    if started:
        # a small object store: the tests pass small results, and a CI container's
        # /dev/shm may be far smaller than Ray's default of 30 % of the memory (each
        # xdist worker that runs a Ray test starts its own instance)
        ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1",
                 log_to_driver=False, configure_logging=False,
                 object_store_memory=200 * 1024 ** 2)
    yield ray
    if started:
        ray.shutdown()
