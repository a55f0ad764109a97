"""Real trips as drive cycles: a measured log's speed, grade and ambient as a DriveCycle.

A log (a schema log, or a logger's export read through a log format) becomes a
:class:`~evgym.cycles.DriveCycle` that ``evgym simulate --cycle``, ``evaluate``
and the environments (``cycles=[...]``) take like any bundled cycle, so a
controller is trained and scored on a real route with its real grade::

    from evgym.discrepancy.log_cycles import load_log_cycle
    cycle = load_log_cycle("TripB02.csv", log_format="bmw-i3-dataport")
    env = gym.make("evgym/BoltBEV-v0", cycles=[cycle])

or ``evgym logs cycle --log-format bmw-i3-dataport TripB02.csv --out cycles/``
and ``evgym simulate --vehicle bolt --cycle cycles/TripB02.csv``.

On the grid ``t_k = t0 + k dt_s`` (the speed trace's span):

- speed: the least-squares fit of a trace linear between grid points, as the
  discrepancy replay grids a log (:meth:`MeasuredLog.on_grid`): the model's
  constant acceleration per step, without a moving average's rounded corners;
  below half a count of the 1 km/h speed sensor it is standstill;
- grade: the log's grade (from its ``grade`` column, or derived from altitude
  by the loader's filter, :func:`evgym.cycles.grade_from_altitude`) at the grid
  points; zero if the log has neither;
- ambient: the log's ambient temperature at the grid points, else its
  ``ambient_c`` metadata, else none (the simulation's default then applies).

Only the route and weather come from the log; the measured battery signals are
what a replay is compared with (``evgym diagnose``), not part of the cycle.
"""

from __future__ import annotations

import math
import os

import numpy as np

from evgym.cycles import DriveCycle
from evgym.discrepancy.logs import MeasuredLog, _point_means, _time_tol, load_log
from evgym.discrepancy.schema import COLUMNS
from evgym.errors import EvgymUserError

__all__ = ["cycle_from_log", "load_log_cycle"]


def cycle_from_log(log: MeasuredLog, dt_s: float = 1.0, *, name: str | None = None
                   ) -> DriveCycle:
    """The log's route as a drive cycle on a ``dt_s`` grid (module docstring)."""
    if isinstance(dt_s, bool) or not isinstance(dt_s, (int, float)) \
            or not math.isfinite(dt_s) or dt_s <= 0:
        raise EvgymUserError(f"dt_s must be a positive number of seconds, got {dt_s!r}")
    t0, t1 = log.start_s, log.end_s
    n = math.floor((t1 - t0) / dt_s + 1e-9)
    if n < 1:
        raise EvgymUserError(f"log {log.name!r}: its speed trace ({t1 - t0:g} s) is shorter than "
                             f"one step of dt_s={dt_s:g} s")
    grid = t0 + dt_s * np.arange(n + 1)
    tol = _time_tol(grid[0], grid[-1])
    speed = _point_means(log.times["speed_mps"], log.values["speed_mps"], grid, dt_s, tol)
    speed = np.where(speed < 0.5 * COLUMNS["speed_mps"].resolution, 0.0, speed)
    grade = (np.interp(grid, log.times["grade"], log.values["grade"])
             if "grade" in log.values else None)
    if "ambient_c" in log.values:
        ambient = np.interp(grid, log.times["ambient_c"], log.values["ambient_c"])
    elif "ambient_c" in log.meta:
        ambient = np.full(grid.size, float(log.meta["ambient_c"]))
    else:
        ambient = None
    return DriveCycle(name or log.name, grid - t0, speed, grade, ambient,
                      f"log {log.source} (from t={t0:g} s, dt {dt_s:g} s)")


def load_log_cycle(path: str | os.PathLike, *, log_format=None, dt_s: float = 1.0,
                   max_gap_s: float = 5.0) -> DriveCycle:
    """Read one log (a schema log, or an export with ``log_format``) as a drive cycle."""
    if os.path.isdir(path):
        raise EvgymUserError(f"{os.fspath(path)}: a folder; give one log file per cycle")
    if log_format is None:
        log = load_log(path, max_gap_s=max_gap_s)
    else:
        from evgym.discrepancy.log_formats import load_foreign_logs

        (log,) = load_foreign_logs([path], log_format, max_gap_s=max_gap_s)
    return cycle_from_log(log, dt_s)
