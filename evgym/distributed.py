"""Ray for evgym's batch work: run independent cells as Ray tasks, in order.

::

    from evgym.distributed import ray_map
    results = ray_map(run_one, [(a, 1), (b, 2)], workers=2)   # == [run_one(a, 1), ...]

Ray is optional (the ``ray`` extra, ``pip install 'evgym[ray]'``) and imported only
here, inside the functions: ``import evgym.distributed`` costs nothing, and without
Ray a call raises :class:`RayNotInstalled` (a user error: the request needs an
extra that is not installed) with the command that installs it.

Where Ray runs (docs/scaling.md):

- no ``address``: Ray starts on this machine with ``workers`` CPUs (the embedded
  default), no dashboard, and is shut down afterwards;
- ``address`` (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``): this process
  joins that cluster, and ``workers`` caps how many cells run at once;
- a Ray already initialized in this process (a test fixture, a notebook) is used
  as it is and left running.

Each cell is a task of ``cpus_per_task`` CPUs (1: evgym's physics and the small
policies are single-threaded). Results come back in the order of ``items``,
whatever order the tasks finish in; a cell that raises re-raises its exception
here (Ray's ``RayTaskError`` is an instance of the cell's exception class).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence

from evgym.errors import EvgymUserError

INSTALL_HINT = "pip install 'evgym[ray]'"


class RayNotInstalled(EvgymUserError):
    """Ray was asked for (``--workers``, ``--address``, ``evgym sweep``) but is not
    installed."""


def import_ray(what: str = "this"):
    """``import ray``, or :class:`RayNotInstalled` naming ``what`` needs it."""
    try:
        import ray
    except ImportError as exc:
        raise RayNotInstalled(f"{what} runs on Ray, which is not installed: "
                              f"{INSTALL_HINT}") from exc
    return ray


def _check_workers(workers) -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"workers must be a positive integer or None, got {workers!r}")


@contextlib.contextmanager
def ray_session(workers: int | None = None, address: str | None = None,
                what: str = "this") -> Iterator:
    """A connected Ray for the duration of the block (see the module doc); yields
    the ``ray`` module."""
    _check_workers(workers)
    ray = import_ray(what)
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def ray_map(fn: Callable, items: Sequence[tuple], *, workers: int | None = None,
            address: str | None = None, cpus_per_task: float = 1.0,
            progress: Callable[[int, int], None] | None = None,
            what: str = "this") -> list:
    """``[fn(*item) for item in items]``, each call a Ray task; in ``items``' order.

    At most ``workers`` tasks are in flight at once (None: as many as the cluster's
    CPUs allow). ``progress(done, total)`` is called as the tasks finish.
    ``fn`` and the items must pickle (a module-level function, plain data).
    """
    _check_workers(workers)
    items = list(items)
    if not items:
        return []
    with ray_session(workers, address, what) as ray:
        task = ray.remote(num_cpus=cpus_per_task)(fn)
        cap = len(items) if workers is None else workers
        out: list = [None] * len(items)
        index_of, pending, nxt, done = {}, [], 0, 0
        while nxt < len(items) or pending:
            while nxt < len(items) and len(pending) < cap:
                ref = task.remote(*items[nxt])
                index_of[ref] = nxt
                pending.append(ref)
                nxt += 1
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                out[index_of.pop(ref)] = ray.get(ref)
                done += 1
                if progress:
                    progress(done, len(items))
        return out
