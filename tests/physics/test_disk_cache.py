"""The disk cache of the physics' tables (evgym.physics.disk_cache)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evgym.physics import disk_cache, engine
from evgym.vehicles import load_vehicle


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(disk_cache.ENV_VAR, str(tmp_path / "cache"))
    return tmp_path / "cache"


def counting_build(value: float):
    calls = []

    def build():
        calls.append(1)
        return {"a": np.full(3, value), "b": np.arange(4.0)}
    return build, calls


def test_a_second_call_reads_the_entry_instead_of_building(cache):
    build, calls = counting_build(1.5)
    first = disk_cache.cached_arrays("t", ("p", 1), build)
    second = disk_cache.cached_arrays("t", ("p", 1), build)
    assert len(calls) == 1
    assert len(list(cache.glob("t-*.npz"))) == 1
    for k in ("a", "b"):
        np.testing.assert_array_equal(second[k], first[k])
    # other parameters or another table name: another entry
    disk_cache.cached_arrays("t", ("p", 2), build)
    disk_cache.cached_arrays("u", ("p", 1), build)
    assert len(calls) == 3
    assert len(list(cache.glob("*.npz"))) == 3
    assert not list(cache.glob("*.tmp"))


def test_a_damaged_or_foreign_entry_is_rebuilt(cache):
    build, calls = counting_build(2.0)
    disk_cache.cached_arrays("t", ("p", 1), build)
    (path,) = cache.glob("t-*.npz")
    path.write_bytes(b"not a zip file")
    got = disk_cache.cached_arrays("t", ("p", 1), build)
    assert len(calls) == 2
    np.testing.assert_array_equal(got["a"], np.full(3, 2.0))
    # an entry whose stored key is another one's (a truncated-name clash) is not used
    np.savez(path, __key__=np.array("another key"), a=np.zeros(3), b=np.zeros(4))
    got = disk_cache.cached_arrays("t", ("p", 1), build)
    assert len(calls) == 3
    np.testing.assert_array_equal(got["a"], np.full(3, 2.0))


def test_off_or_unwritable_cache_builds_in_memory(tmp_path, monkeypatch):
    build, calls = counting_build(3.0)
    monkeypatch.setenv(disk_cache.ENV_VAR, "off")
    assert disk_cache.cache_dir() is None
    disk_cache.cached_arrays("t", ("p", 1), build)
    disk_cache.cached_arrays("t", ("p", 1), build)
    assert len(calls) == 2
    blocker = tmp_path / "a-file"
    blocker.write_text("a file where the cache folder would go")
    monkeypatch.setenv(disk_cache.ENV_VAR, str(blocker / "cache"))
    got = disk_cache.cached_arrays("t", ("p", 1), build)
    np.testing.assert_array_equal(got["b"], np.arange(4.0))
    assert blocker.read_text().startswith("a file")


def test_default_folder_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv(disk_cache.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert disk_cache.cache_dir() == tmp_path / "evgym"


def test_penalty_map_from_the_cache_equals_its_build(cache):
    p = load_vehicle("volt").engine
    # a coarse map (one start torque per cell, two speeds) keeps the build short
    d = dataclasses.replace(p.dynamics, map_starts_per_axis=1,
                            map_speed_radps=p.dynamics.map_speed_radps[:2],
                            map_d_torque_nm=(0.0, 20.0, 70.0),
                            map_d_speed_radps=p.dynamics.map_d_speed_radps[:3])
    coarse = dataclasses.replace(p, dynamics=d)
    built = engine._build_penalty_map(coarse)
    engine._penalty_map_cached.cache_clear()
    first = engine.transient_penalty_map(coarse)  # builds and stores
    engine._penalty_map_cached.cache_clear()
    second = engine.transient_penalty_map(coarse)  # reads the entry
    assert len(list(cache.glob("transient_penalty_map-*.npz"))) == 1
    for got in (first, second):
        for f in engine.TransientPenaltyMap._fields:
            np.testing.assert_array_equal(getattr(got, f), getattr(built, f))
            assert not getattr(got, f).flags.writeable
    assert second.penalty_g.shape == (2, 5, 5)
