"""Batched episode core shared by the single and vector Gymnasium envs.

An :class:`EpisodeCore` runs ``num_envs`` episodes side by side. Each episode
drives its own cycle (drawn from a set, optionally a random sub-segment of it)
from its own initial SOC, ambient and battery temperature, with its own random
number generator. The step is one batched physics call for all episodes: per-env
demand is gathered from padded cycle arrays with fancy indexing, never with a
Python loop over envs. Only (re)setting episodes draws from each env's own
generator in turn, which is what makes N batched episodes equal N single-env
episodes exactly.

The core knows nothing about a particular vehicle. A subclass (the BEV core in
:mod:`evgym.envs.bev_env`, later a Volt PHEV core) fills in the hooks:

- :meth:`EpisodeCore.initial_state`: vehicle state for a batch of new episodes;
- :meth:`EpisodeCore.make_demand`: the physics' demand record for one step;
- :meth:`EpisodeCore.controls_from_actions`: validated actions -> controls;
- :meth:`EpisodeCore.physics_step`: one batched physics step;
- :meth:`EpisodeCore.soc` and :attr:`EpisodeCore.soc_min`: battery-empty end;
- :meth:`EpisodeCore.vehicle_features` / :meth:`EpisodeCore.vehicle_feature_bounds`:
  the vehicle part of the observation;
- :meth:`EpisodeCore.reward_terms`: named reward terms (they sum to the reward);
- :meth:`EpisodeCore.step_info` / :meth:`EpisodeCore.state_info`: unscaled signals.

Observation layout (all float32, clipped into the bounds of the space)::

    [speed / 40 m/s, accel / 4 m/s^2, *vehicle features, ambient / 50 degC,
     next preview_steps sample speeds / 40 m/s,
     (with route_preview_s) mean speed over each horizon ahead / 40 m/s, time to go]

Episode end: ``truncated`` when the episode's (segment of the) cycle is used up
(the time limit lives here, so envs are registered with
``max_episode_steps=None``); ``terminated`` when the SOC reaches the vehicle's
``soc_min`` (battery empty). A terminated step is never also reported truncated.
"""

from __future__ import annotations

import difflib
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from evgym.config import close_match
from evgym.cycles import DriveCycle, load_cycle
from evgym.cycles.cycle import AMBIENT_RANGE_C
from evgym.errors import EvgymUserError
from evgym.vehicles.rows import map_rows, scatter_rows

# Scales of the cycle features (docs/design.md "Envs": documented, scaled features).
SPEED_SCALE_MPS = 40.0
ACCEL_SCALE_MPS2 = 4.0
AMBIENT_SCALE_C = 50.0
# Generous but finite bounds of the scaled features (values are clipped into them):
# 80 m/s (288 km/h), 12 m/s^2, -100..+100 degC.
SPEED_BOUNDS = (0.0, 2.0)
ACCEL_BOUNDS = (-3.0, 3.0)
AMBIENT_BOUNDS = (-2.0, 2.0)

# Ambient temperature when neither the options nor the cycle give one; the same
# default as evgym.simulate (SAE J1263 reference temperature).
DEFAULT_AMBIENT_C = 20.0

DEFAULT_CYCLES = ("wltc3b",)
DEFAULT_MIN_SEGMENT_S = 300.0

RESET_OPTION_KEYS = ("cycle", "init_soc", "ambient_c", "batt_temp_c", "random_segment")

# Ranges in which the episode options must lie (ambient: the cycles' range).
BATT_TEMP_RANGE_C = (-40.0, 60.0)


# --------------------------------------------------------------------------- option parsing


def as_range(value, name: str, lo: float, hi: float) -> tuple[float, float]:
    """``value`` (a number, or a ``(low, high)`` pair) as a validated (low, high)."""
    if isinstance(value, (str, bytes)) or _is_bool(value):
        raise ValueError(f"{name} must be a number or a (low, high) pair, got {value!r}")
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()  # a 0-d array is a number
    if isinstance(value, Sequence) or isinstance(value, np.ndarray):
        if any(_is_bool(v) for v in np.ravel(np.asarray(value, dtype=object))):
            raise ValueError(f"{name} must be a number or a (low, high) pair, got {value!r}")
        if len(value) != 2:
            raise ValueError(f"{name} must be a number or a (low, high) pair, got {value!r}")
        pair = value
    else:
        pair = (value, value)
    try:
        low, high = float(pair[0]), float(pair[1])
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or a (low, high) pair, got {value!r}") from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if low > high:
        raise ValueError(f"{name} range must have low <= high, got {value!r}")
    if low < lo or high > hi:
        raise ValueError(f"{name} must lie within [{lo:g}, {hi:g}], got {value!r}")
    return low, high


def _is_bool(value) -> bool:
    """True for Python / NumPy booleans (also as 0-d arrays): not numbers here."""
    return isinstance(value, (bool, np.bool_)) or (
        isinstance(value, np.ndarray) and value.dtype == bool)


def _draw(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    """A fixed value, or a uniform draw from the env's generator for a range."""
    low, high = bounds
    return low if low == high else float(rng.uniform(low, high))


def draw_segment(rng: np.random.Generator, n_steps: int, min_segment_s: float,
                 max_segment_s: float | None, dt_s: float) -> tuple[int, int]:
    """(start, number of steps) of a random segment of a cycle of ``n_steps`` steps:
    its length uniform in [min_segment_s, max_segment_s] (capped at the cycle),
    then its start uniform; two draws from ``rng``, in that order."""
    lo = min(n_steps, max(1, int(round(min_segment_s / dt_s))))
    hi = n_steps if max_segment_s is None else min(
        n_steps, max(lo, int(round(max_segment_s / dt_s))))
    length = int(rng.integers(lo, hi + 1))
    start = int(rng.integers(0, n_steps - length + 1))
    return start, length


def _positive(value, name: str, allow_none: bool = False, allow_zero: bool = False):
    if value is None and allow_none:
        return None
    if _is_bool(value):
        raise ValueError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} "
                         f"finite number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        raise ValueError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} "
                         f"finite number, got {value!r}")
    return x


def _flag(value, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _horizon_list(value, name: str = "route_preview_s") -> tuple[float, ...]:
    """Route preview horizons [s]: a sequence of distinct positive numbers."""
    if isinstance(value, (str, bytes)) or np.ndim(value) != 1:
        raise ValueError(f"{name} must be a list of horizons in seconds, got {value!r}")
    out = tuple(_positive(h, f"{name} entry") for h in value)
    if len(set(out)) != len(out):
        raise ValueError(f"{name} has repeated horizons: {list(value)!r}")
    return out


def _horizons(value, dt_s: float) -> tuple[float, ...]:
    """Route preview horizons [s]: a sequence of distinct numbers of at least one step."""
    out = _horizon_list(value)
    short = [h for h in out if round(h / dt_s) < 1]
    if short:
        raise ValueError(f"route_preview_s horizons {short} are shorter than one step "
                         f"({dt_s:g} s)")
    return out


def cycle_index_option(value, cycle_names: Sequence[str]) -> int:
    """Index in ``cycle_names`` of the reset option ``cycle``: an index, or a name
    (any case); raises ValueError naming the option, with a close match if any."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        if 0 <= value < len(cycle_names):
            return int(value)
        raise ValueError(f"options['cycle'] index {value} is outside 0.."
                         f"{len(cycle_names) - 1}")
    if isinstance(value, str):
        key = value.strip().lower()
        for i, name in enumerate(cycle_names):
            if name.lower() == key:
                return i
        close = difflib.get_close_matches(value, list(cycle_names), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"options['cycle'] = {value!r} is not in this env's cycle set "
                         f"{list(cycle_names)}{hint}")
    raise ValueError(f"options['cycle'] must be a cycle name or index, got {value!r}")


def load_cycle_set(cycles, dt_s: float | None) -> tuple[list[DriveCycle], float]:
    """Load names / paths / DriveCycles onto one uniform time step.

    With ``dt_s`` every cycle is resampled to it; without, every cycle must
    already be uniformly sampled on one common step.
    """
    if cycles is None:
        cycles = list(DEFAULT_CYCLES)
    if isinstance(cycles, (str, os.PathLike, DriveCycle)):
        cycles = [cycles]
    cycles = list(cycles)
    if not cycles:
        raise EvgymUserError("cycles must name at least one cycle, got an empty list")
    dt = _positive(dt_s, "dt_s", allow_none=True)
    loaded = []
    for spec in cycles:
        if isinstance(spec, DriveCycle):
            cyc = spec if dt is None else spec.resample(dt)
        elif isinstance(spec, (str, os.PathLike)):
            cyc = load_cycle(spec, dt_s=dt)
        else:
            raise EvgymUserError("cycles must be cycle names, CSV paths or DriveCycle objects, "
                                 f"got {spec!r}")
        loaded.append(cyc)
    steps = []
    for cyc in loaded:
        d = np.diff(cyc.time_s)
        if not np.allclose(d, d[0], rtol=1e-6, atol=1e-9):
            raise EvgymUserError(f"cycle {cyc.name!r} is not uniformly sampled (steps from "
                                 f"{d.min():g} to {d.max():g} s); pass dt_s=1.0 to resample it")
        steps.append(float(d[0]))
    if not np.allclose(steps, steps[0], rtol=1e-6):
        listing = ", ".join(f"{c.name}: {s:g} s" for c, s in zip(loaded, steps, strict=True))
        raise EvgymUserError(f"cycles have different time steps ({listing}); pass dt_s=... to "
                             "resample them all onto one step")
    return loaded, (steps[0] if dt is None else dt)


def _pad(rows: list[np.ndarray]) -> np.ndarray:
    """Stack 1-D arrays of different lengths, padding each with its last value."""
    width = max(r.size for r in rows)
    out = np.empty((len(rows), width))
    for i, r in enumerate(rows):
        out[i, : r.size] = r
        out[i, r.size:] = r[-1]
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------- action checks


def check_action(space: spaces.Space, action) -> np.ndarray:
    """Validate one action against ``space``; raise ValueError naming both.

    Box actions may have any real dtype (checked in float64 against the bounds,
    never clipped); Discrete and MultiDiscrete actions must be integers. Returns
    the action as an array (float64 for Box, int64 otherwise).
    """
    return check_batch_actions(space, action, None)


_SMALL_BOX = 8  # entries of a Box action checked with Python floats (one action)


def check_batch_actions(space: spaces.Space, actions, num_envs: int | None) -> np.ndarray:
    """Validate a batch of actions (leading axis ``num_envs``; None = one action).

    Discrete, MultiDiscrete (integers within ``start..start+nvec-1`` in every entry)
    and Box spaces; raises ValueError naming the action and the space, never clips.
    """
    where = "" if num_envs is None else " batch"
    lead = () if num_envs is None else (num_envs,)
    try:
        arr = np.asarray(actions)
    except Exception:  # ragged lists and the like
        raise ValueError(f"action{where} {actions!r} is not in the action space {space}: "
                         "cannot convert it to an array") from None

    def fail(reason: str, env: int | None = None):
        who = f" (env {env})" if env is not None and num_envs is not None else ""
        raise ValueError(f"action{where} {actions!r}{who} is not in the action space "
                         f"{space}: {reason}")

    if (num_envs is None and type(space) is spaces.Discrete
            and isinstance(actions, (int, np.integer)) and not isinstance(actions, bool)
            and space.start <= actions < space.start + space.n):
        return np.asarray(actions, dtype=np.int64)  # the common case, in one test
    if (num_envs is None and type(space) is spaces.Box and arr.shape == space.shape
            and arr.dtype.kind in "iubf" and arr.size <= _SMALL_BOX):
        # one small action, every entry finite and in bounds (the common case): Python
        # floats are cheaper than numpy's ufuncs on a handful of values
        if all(lo <= v <= hi and math.isfinite(v)
               for v, lo, hi in zip(arr.ravel().tolist(), space.low.ravel().tolist(),
                                    space.high.ravel().tolist(), strict=True)):
            return arr.astype(np.float64)
    if isinstance(space, (spaces.Discrete, spaces.MultiDiscrete)):
        multi = isinstance(space, spaces.MultiDiscrete)
        shape = lead + space.shape  # Discrete: ()
        if arr.shape != shape:
            fail(f"expected shape {shape}, got {arr.shape}")
        if arr.dtype.kind not in ("iu" if multi else "iub"):
            if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
                fail("NaN or inf is not an action")
            fail(("a MultiDiscrete action must be integers" if multi else
                  "a Discrete action must be an integer") + f", got dtype {arr.dtype}")
        vals = arr.astype(np.int64).reshape(num_envs if lead else 1, -1)
        start = np.asarray(space.start, dtype=np.int64).reshape(1, -1)
        end = start + np.asarray(space.nvec if multi else space.n, dtype=np.int64).reshape(1, -1)
        bad = ((vals < start) | (vals >= end)).any(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            if multi:
                fail(f"{vals[k].tolist()} is outside {start[0].tolist()}.."
                     f"{(end - 1)[0].tolist()}", k)
            fail(f"{vals[k, 0]} is outside {start[0, 0]}..{end[0, 0] - 1}", k)
        return arr.astype(np.int64)
    if isinstance(space, spaces.Box):
        shape = lead + space.shape
        if arr.shape != shape:
            fail(f"expected shape {shape}, got {arr.shape}")
        if arr.dtype.kind not in "iubf":
            fail(f"expected real numbers, got dtype {arr.dtype}")
        x = arr.astype(np.float64)
        # one pass for the common case (every entry finite and in bounds; NaN fails both)
        if ((x >= space.low) & (x <= space.high)).all() and np.isfinite(x).all():
            return x
        flat = x.reshape(num_envs if lead else 1, -1)
        nonfinite = ~np.isfinite(flat).all(axis=1)
        if nonfinite.any():
            fail("NaN or inf is not an action", int(np.flatnonzero(nonfinite)[0]))
        low = np.asarray(space.low, dtype=np.float64).reshape(1, -1)
        high = np.asarray(space.high, dtype=np.float64).reshape(1, -1)
        out = ((flat < low) | (flat > high)).any(axis=1)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            fail(f"{flat[i].tolist()} is outside the bounds [{space.low.tolist()}, "
                 f"{space.high.tolist()}] (actions are not clipped)", i)
        return x
    raise TypeError(f"unsupported action space {space}")


# --------------------------------------------------------------------------- the core


class EpisodeCore(ABC):
    """N episodes on their own cycles, advanced by one batched physics step.

    Parameters
    ----------
    num_envs:
        Number of episodes held side by side (1 for the single env).
    cycles:
        Cycle set: bundled names (``udds``, ``hwfet``, ``us06``, ``wltc3b``), CSV
        paths or :class:`DriveCycle` objects. Each episode draws one uniformly
        (default ``["wltc3b"]``).
    random_segment:
        Drive a random sub-segment of the cycle instead of the whole cycle: its
        length is drawn uniformly in ``[min_segment_s, max_segment_s]`` (capped at
        the cycle's duration), then its start uniformly.
    min_segment_s, max_segment_s:
        Segment length bounds [s]; ``max_segment_s=None`` means the whole cycle.
    init_soc:
        Initial SOC, a number or a ``(low, high)`` range drawn uniformly per
        episode; must lie above the vehicle's ``soc_min``.
    ambient_c:
        Ambient temperature [degC], a number or a range; ``None`` uses the
        cycle's ambient column if it has one, else 20 degC.
    batt_temp_c:
        Initial battery temperature [degC], a number or a range; ``None``
        starts the battery at the ambient temperature.
    dt_s:
        Resample every cycle onto this step [s]; ``None`` keeps the cycles' own
        (common, uniform) step.
    preview_s:
        Length of the speed preview in the observation [s] (``round(preview_s /
        dt_s)`` future samples; 0 for none).
    route_preview_s:
        Horizons [s] of a route preview, as a navigation system knows the trip
        ahead (default ``()``: none). Adds, per horizon ``H``, the mean speed over
        the next ``H`` s of the episode (``mean_speed_next_{H}s``; past the
        episode's end the vehicle counts as standing, the trip is over), and one
        ``time_to_go``: the episode time left / the longest horizon, clipped to 1.
    record_history:
        Keep per-step traces of :attr:`history_signals` (for rendering).
    """

    #: info keys recorded per step when ``record_history`` (rendering).
    history_signals: tuple[str, ...] = ("speed_mps", "soc")

    def __init__(self, num_envs: int = 1, *, cycles=None, random_segment: bool = False,
                 min_segment_s: float = DEFAULT_MIN_SEGMENT_S,
                 max_segment_s: float | None = None, init_soc=0.9, ambient_c=None,
                 batt_temp_c=None, dt_s: float | None = None, preview_s: float = 5.0,
                 route_preview_s=(), record_history: bool = False):
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.cycles, self.dt_s = load_cycle_set(cycles, dt_s)
        self.cycle_names = [c.name for c in self.cycles]
        self._cycle_name_array = np.array(self.cycle_names, dtype=object)
        self.random_segment = _flag(random_segment, "random_segment")
        self.min_segment_s = _positive(min_segment_s, "min_segment_s")
        self.max_segment_s = _positive(max_segment_s, "max_segment_s", allow_none=True)
        if self.max_segment_s is not None and self.max_segment_s < self.min_segment_s:
            raise ValueError(f"max_segment_s must be >= min_segment_s ({self.min_segment_s:g}),"
                             f" got {max_segment_s!r}")
        if not self.soc_min < 1.0:
            raise ValueError(f"vehicle soc_min {self.soc_min} leaves no usable SOC")
        self.init_soc = as_range(init_soc, "init_soc", 0.0, 1.0)
        if self.init_soc[0] <= self.soc_min:
            raise ValueError(f"init_soc must lie above the vehicle's soc_min ({self.soc_min:g})"
                             f" or the episode ends at once, got {init_soc!r}")
        self.ambient_c = None if ambient_c is None else as_range(ambient_c, "ambient_c",
                                                                 *AMBIENT_RANGE_C)
        self.batt_temp_c = None if batt_temp_c is None else as_range(
            batt_temp_c, "batt_temp_c", *BATT_TEMP_RANGE_C)
        preview = _positive(preview_s, "preview_s", allow_zero=True)
        if 0.0 < preview and round(preview / self.dt_s) < 1:
            raise ValueError(f"preview_s {preview:g} is shorter than one step ({self.dt_s:g} "
                             "s); give 0 for no preview")
        self.preview_s = preview
        self.preview_steps = int(round(preview / self.dt_s))
        self.route_preview_s = _horizons(route_preview_s, self.dt_s)
        self.route_steps = np.array([int(round(h / self.dt_s)) for h in self.route_preview_s],
                                    dtype=np.int64)

        # Padded per-sample arrays (n_cycles, max_samples).
        self.n_cycle_steps = np.array([c.n_steps for c in self.cycles], dtype=np.int64)
        self._time_s = _pad([c.time_s for c in self.cycles])
        self._speed = _pad([c.speed_mps for c in self.cycles])
        self._grade = _pad([c.grade for c in self.cycles])
        self._amb = _pad([c.ambient_c if c.ambient_c is not None
                          else np.full(c.time_s.size, DEFAULT_AMBIENT_C) for c in self.cycles])
        # _speed_sum[c, j]: sum of the first j sample speeds (route preview means)
        self._speed_sum = np.concatenate([np.zeros((len(self.cycles), 1)),
                                          np.cumsum(self._speed, axis=1)], axis=1)

        n = self.num_envs
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.cycle_index = np.zeros(n, dtype=np.int64)
        self.k = np.zeros(n, dtype=np.int64)  # current sample index (start of next step)
        self.start = np.zeros(n, dtype=np.int64)
        self.end = np.zeros(n, dtype=np.int64)  # last sample index of the episode
        self.episode_step = np.zeros(n, dtype=np.int64)
        self.amb_const = np.full(n, np.nan)  # NaN: ambient from the cycle
        self.state = None
        self._last_physics = None  # (demand, controls, result) of the last step
        self._ends_outside = None  # step(ends=...) of the step being taken
        self.record_history = bool(record_history)
        self.history: dict[str, np.ndarray] = {}
        if self.record_history:
            width = int(self.n_cycle_steps.max()) + 1
            self.history = {k: np.zeros((n, width)) for k in self.history_signals}

        names, low, high = self.vehicle_feature_bounds()
        preview_names = [f"preview_speed_{j}" for j in range(1, self.preview_steps + 1)]
        route_names = [f"mean_speed_next_{h:g}s" for h in self.route_preview_s]
        route_names += ["time_to_go"] if route_names else []
        self.observation_names = ["speed", "accel", *names, "ambient", *preview_names,
                                  *route_names]
        p, r = self.preview_steps, len(self.route_preview_s)
        route_low = np.zeros(r + 1 if r else 0)
        route_high = np.concatenate([np.full(r, SPEED_BOUNDS[1]), [1.0]]) if r else route_low
        self.obs_low = np.concatenate([[SPEED_BOUNDS[0], ACCEL_BOUNDS[0]], low,
                                       [AMBIENT_BOUNDS[0]], np.full(p, SPEED_BOUNDS[0]),
                                       route_low]).astype(np.float32)
        self.obs_high = np.concatenate([[SPEED_BOUNDS[1], ACCEL_BOUNDS[1]], high,
                                        [AMBIENT_BOUNDS[1]], np.full(p, SPEED_BOUNDS[1]),
                                        route_high]).astype(np.float32)
        self.single_observation_space = spaces.Box(self.obs_low, self.obs_high,
                                                   dtype=np.float32)

    # ------------------------------------------------------------------ hooks

    @property
    @abstractmethod
    def soc_min(self) -> float:
        """SOC at which the episode terminates (battery empty)."""

    @property
    @abstractmethod
    def single_action_space(self) -> spaces.Space:
        """Action space of one episode."""

    @abstractmethod
    def initial_state(self, n: int, soc: np.ndarray, batt_temp_c: np.ndarray,
                      v_mps: np.ndarray):
        """Vehicle state (NamedTuple of arrays, batch ``n``) for new episodes."""

    @abstractmethod
    def make_demand(self, v0_mps, v1_mps, grade, ambient_c, dt_s: float):
        """The physics' demand record for one step of every env."""

    @abstractmethod
    def controls_from_actions(self, actions: np.ndarray, state, demand):
        """Validated batched actions -> (controls, dict of per-env info arrays)."""

    @abstractmethod
    def physics_step(self, state, demand, controls):
        """One batched physics step -> (result, next_state)."""

    @abstractmethod
    def soc(self, state) -> np.ndarray:
        """Battery SOC of every env."""

    @abstractmethod
    def vehicle_feature_bounds(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(names, low, high) of the vehicle features of the observation."""

    @abstractmethod
    def vehicle_features(self, state, demand) -> np.ndarray:
        """Scaled vehicle features, shape (num_envs, n_features), float64."""

    @abstractmethod
    def reward_terms(self, result, demand, controls) -> dict[str, np.ndarray]:
        """Named reward terms per env; the reward is their sum (in dict order)."""

    @abstractmethod
    def step_info(self, result, demand, controls) -> dict[str, np.ndarray]:
        """Unscaled signals of the step just taken, per env."""

    def state_info(self, state) -> dict[str, np.ndarray]:
        """Unscaled signals of the current state (also in reset infos)."""
        return {}

    # ------------------------------------------------------------------ episodes

    def seed(self, index: int, seed: int | None) -> None:
        """Give env ``index`` a fresh generator ``np.random.default_rng(seed)``."""
        self.rngs[index] = np.random.default_rng(seed)

    def _cycle_index_option(self, value) -> int:
        return cycle_index_option(value, self.cycle_names)

    def _parse_options(self, options: Mapping[str, Any] | None) -> dict:
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict, got {options!r}")
        for key in options:
            if key not in RESET_OPTION_KEYS:
                raise ValueError(f"unknown reset option {key!r}"
                                 f"{close_match(key, RESET_OPTION_KEYS)} (options must be among "
                                 f"{list(RESET_OPTION_KEYS)})")
        out: dict[str, Any] = {}
        if "cycle" in options:
            out["cycle"] = self._cycle_index_option(options["cycle"])
        if "init_soc" in options:
            out["init_soc"] = as_range(options["init_soc"], "options['init_soc']", 0.0, 1.0)
            if out["init_soc"][0] <= self.soc_min:
                raise ValueError(f"options['init_soc'] must lie above soc_min "
                                 f"({self.soc_min:g}), got {options['init_soc']!r}")
        if "ambient_c" in options:
            out["ambient_c"] = (None if options["ambient_c"] is None else
                                as_range(options["ambient_c"], "options['ambient_c']",
                                         *AMBIENT_RANGE_C))
        if "batt_temp_c" in options:
            out["batt_temp_c"] = (None if options["batt_temp_c"] is None else
                                  as_range(options["batt_temp_c"], "options['batt_temp_c']",
                                           *BATT_TEMP_RANGE_C))
        if "random_segment" in options:
            if not isinstance(options["random_segment"], (bool, np.bool_)):
                raise ValueError("options['random_segment'] must be True or False, got "
                                 f"{options['random_segment']!r}")
            out["random_segment"] = bool(options["random_segment"])
        return out

    def reset_envs(self, indices, options: Mapping[str, Any] | None = None,
                   segment: tuple[int, int] | None = None) -> None:
        """Start new episodes in envs ``indices``, each drawing from its own generator.

        Draw order per env (fixed, so single and vector envs agree): cycle (if the
        set has several), segment length and start (if random), SOC, ambient,
        battery temperature (each only if given as a range).

        ``segment``: ``(start sample, number of steps)`` of every new episode, given
        from outside instead of the whole cycle or a drawn segment (no draw for it;
        the platoon's followers drive the leader's segment).
        """
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.size == 0:
            return
        opt = self._parse_options(options)
        init_soc = opt.get("init_soc", self.init_soc)
        ambient = opt.get("ambient_c", self.ambient_c)
        batt_temp = opt.get("batt_temp_c", self.batt_temp_c)
        random_segment = opt.get("random_segment", self.random_segment)
        m = idx.size
        soc = np.empty(m)
        temp = np.empty(m)
        for j, i in enumerate(idx):
            rng = self.rngs[i]
            if rng is None:
                rng = self.rngs[i] = np.random.default_rng()
            if "cycle" in opt:
                ci = opt["cycle"]
            else:
                ci = int(rng.integers(len(self.cycles))) if len(self.cycles) > 1 else 0
            n_steps = int(self.n_cycle_steps[ci])
            start, length = 0, n_steps
            if segment is not None:
                start, length = int(segment[0]), int(segment[1])
                if not (0 <= start and 1 <= length and start + length <= n_steps):
                    raise ValueError(f"segment {segment!r} does not fit the cycle "
                                     f"{self.cycle_names[ci]!r} of {n_steps} steps")
            elif random_segment:
                start, length = draw_segment(rng, n_steps, self.min_segment_s,
                                             self.max_segment_s, self.dt_s)
            soc[j] = _draw(rng, init_soc)
            amb = np.nan if ambient is None else _draw(rng, ambient)
            amb_start = self._amb[ci, start] if np.isnan(amb) else amb
            temp[j] = amb_start if batt_temp is None else _draw(rng, batt_temp)
            self.cycle_index[i] = ci
            self.start[i] = start
            self.k[i] = start
            self.end[i] = start + length
            self.amb_const[i] = amb
            self.episode_step[i] = 0
        v0 = self._speed[self.cycle_index[idx], self.start[idx]]
        new = self.initial_state(m, soc, temp, v0)
        if self.state is None or m == self.num_envs and np.array_equal(
                idx, np.arange(self.num_envs)):
            self.state = new
        else:
            self.state = scatter_rows(self.state, idx, new)
        if self.record_history:
            info = self.state_info(self.state)
            info.update(self.cycle_info())
            for key, trace in self.history.items():
                trace[idx] = 0.0
                if key in info:
                    trace[idx, 0] = np.asarray(info[key], dtype=float)[idx]

    # ------------------------------------------------------------------ stepping

    def demand_at(self, speeds: tuple[np.ndarray, np.ndarray] | None = None):
        """Demand of the step starting at each env's current sample.

        ``speeds``: ``(v0, v1)`` per env [m/s], the step's start and end speeds when
        the vehicles do not drive the cycle's speed themselves (the platoon's
        followers); grade and ambient are still the cycle's at each env's sample.
        """
        c, k = self.cycle_index, self.k
        k1 = np.minimum(k + 1, self.end)  # at the episode's end: hold speed
        amb = np.where(np.isnan(self.amb_const), 0.5 * (self._amb[c, k] + self._amb[c, k1]),
                       self.amb_const)
        v0, v1 = (self._speed[c, k], self._speed[c, k1]) if speeds is None else speeds
        return self.make_demand(v0, v1, 0.5 * (self._grade[c, k] + self._grade[c, k1]), amb,
                                self.dt_s)

    def step(self, actions: np.ndarray, speeds: tuple[np.ndarray, np.ndarray] | None = None,
             ends: np.ndarray | None = None):
        """Advance every env by one step with validated batched ``actions``.

        Returns ``(reward, terminated, truncated, terms, info)``, arrays over envs
        (``terms`` and ``info`` are dicts of arrays). Envs already at their
        episode's end are stepped too (holding speed) so that the step stays one
        batched call; their results are for the caller to discard (autoreset).

        ``speeds``: the step's ``(v0, v1)`` per env instead of the cycle's (see
        :meth:`demand_at`). ``ends``: bool per env, episodes that end with this step
        for a reason outside the core (a platoon collision); end-of-episode reward
        terms (:meth:`episode_ends`) count them; ``terminated`` / ``truncated`` do not.
        """
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        self._ends_outside = ends
        demand = self.demand_at(speeds)
        controls, control_info = self.controls_from_actions(actions, self.state, demand)
        result, next_state = self.physics_step(self.state, demand, controls)
        self._last_physics = (demand, controls, result)
        self.state = next_state
        self.k = np.minimum(self.k + 1, self.end)
        self.episode_step = self.episode_step + 1
        terms = self.reward_terms(result, demand, controls)
        reward = np.zeros(self.num_envs)
        for value in terms.values():
            reward = reward + value
        terminated = self.soc(next_state) <= self.soc_min
        truncated = (self.k >= self.end) & ~terminated
        info = self.step_info(result, demand, controls)
        info.update(control_info)
        self._ends_outside = None
        if self.record_history:
            self._record_history(info, next_state)
        return reward, terminated, truncated, terms, info

    def episode_ends(self, soc_next: np.ndarray) -> np.ndarray:
        """Which envs' step just taken is the last of their episode: the cycle (or
        segment) is used up, the battery is empty, or ``step(ends=...)`` says so."""
        out = (self.k >= self.end) | (soc_next <= self.soc_min)
        outside = getattr(self, "_ends_outside", None)
        return out if outside is None else out | outside

    def _record_history(self, info: dict, next_state) -> None:
        """Write the step just taken into the traces of :attr:`history` (rendering)."""
        col = np.minimum(self.episode_step, next(iter(self.history.values())).shape[1] - 1)
        rows = np.arange(self.num_envs)
        state_info = self.state_info(next_state)
        for key, trace in self.history.items():
            src = info.get(key, state_info.get(key))
            if src is not None:
                trace[rows, col] = np.asarray(src, dtype=float)

    def last_step_physics(self):
        """``(demand, controls, result)`` of the last :meth:`step`, or None before one.

        A read-only hook for checks from outside (``benchmarks/soak.py``: component
        limits and the energy audit need physical quantities that ``info`` does not
        carry). The three are the physics' own records (e.g.
        :class:`~evgym.vehicles.bev.BEVStepResult`) with one row per env, returned as
        read-only copies, so calling this changes nothing. Rows of envs whose episode
        had already ended are the held-speed steps that the vector env discards
        (autoreset).
        """
        if self._last_physics is None:
            return None

        def frozen(a: np.ndarray) -> np.ndarray:
            out = np.array(a, copy=True)
            out.setflags(write=False)
            return out

        return tuple(map_rows(part, frozen) for part in self._last_physics)

    def cycle_info(self) -> dict[str, np.ndarray]:
        """Where each env is on its cycle (time_s on the cycle's clock, speed)."""
        c, k = self.cycle_index, self.k
        amb = np.where(np.isnan(self.amb_const), self._amb[c, k], self.amb_const)
        return {"time_s": self._time_s[c, k].copy(), "speed_mps": self._speed[c, k].copy(),
                "ambient_c": amb, "episode_step": self.episode_step.copy(),
                "cycle": self._cycle_name_array[c]}

    def observe(self) -> np.ndarray:
        """Observation of every env, float32 (num_envs, obs_dim), clipped into bounds."""
        demand = self.demand_at()
        c, k = self.cycle_index, self.k
        cols = [demand.v0_mps[:, None] / SPEED_SCALE_MPS,
                demand.accel_mps2[:, None] / ACCEL_SCALE_MPS2,
                self.vehicle_features(self.state, demand),
                np.asarray(demand.ambient_c, dtype=float)[:, None] / AMBIENT_SCALE_C]
        if self.preview_steps:
            ahead = np.minimum(k[:, None] + np.arange(1, self.preview_steps + 1)[None, :],
                               self.end[:, None])
            cols.append(self._speed[c[:, None], ahead] / SPEED_SCALE_MPS)
        if self.route_steps.size:
            cols.append(self.route_features())
        obs = np.concatenate(cols, axis=1)
        return np.clip(obs, self.obs_low, self.obs_high).astype(np.float32)

    def route_features(self) -> np.ndarray:
        """(num_envs, horizons + 1): mean speed over each route horizon ahead / 40 m/s
        (samples after the episode's end count as 0), then the time to go / the
        longest horizon, clipped to 1."""
        c, k, end = self.cycle_index, self.k, self.end
        m = self.route_steps[None, :]
        last = np.minimum(k[:, None] + m, end[:, None])  # last sample inside the window
        total = self._speed_sum[c[:, None], last + 1] - self._speed_sum[c, k + 1][:, None]
        mean = total / m / SPEED_SCALE_MPS
        to_go = np.minimum((end - k) / self.route_steps.max(), 1.0)
        return np.concatenate([mean, to_go[:, None]], axis=1)

    def info_now(self) -> dict[str, np.ndarray]:
        """Signals of the current state of every env (reset info)."""
        info = self.cycle_info()
        info.update(self.state_info(self.state))
        return info

    # ------------------------------------------------------------------ rendering

    def episode_trace(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(time_s, speed_mps) samples of env ``i``'s episode."""
        c, s, e = self.cycle_index[i], self.start[i], self.end[i]
        return self._time_s[c, s:e + 1], self._speed[c, s:e + 1]

    def draw_dashboard(self, i: int, panels: Sequence[tuple[str, str, float]],
                       title: str, size_px: tuple[int, int] = (640, 480)) -> np.ndarray:
        """uint8 (H, W, 3) frame: env ``i``'s speed trace with the current time, then
        one panel per ``(history key, label, scale)``. Imports matplotlib lazily."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import MaxNLocator

        width, height = size_px
        dpi = 100
        fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        axes = fig.subplots(1 + len(panels), 1, sharex=True)
        t, v = self.episode_trace(i)
        t = t - t[0]
        n_done = int(min(self.episode_step[i], t.size - 1))
        axes[0].plot(t, v * 3.6, color="0.6", lw=1)
        axes[0].plot(t[: n_done + 1], v[: n_done + 1] * 3.6, color="C0", lw=1.5)
        axes[0].axvline(t[n_done], color="C3", lw=1)
        axes[0].set_ylabel("km/h")
        axes[0].set_title(f"{title}  {self.cycle_names[self.cycle_index[i]]}  "
                          f"t={t[n_done]:.0f} s", fontsize=9)
        for ax, (key, label, scale) in zip(axes[1:], panels, strict=True):
            trace = self.history.get(key)
            if trace is not None:
                y = trace[i, : n_done + 1] * scale
                ax.plot(t[: n_done + 1], y, color="C1", lw=1.2, drawstyle="steps-post")
                ax.axvline(t[n_done], color="C3", lw=1)
                if np.all(y == np.round(y)):  # integer signals (gear, mode)
                    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_ylabel(label, fontsize=8)
        axes[-1].set_xlabel("episode time (s)")
        for ax in axes:
            ax.tick_params(labelsize=7)
        fig.tight_layout()
        canvas.draw()
        frame = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        return frame


class CompiledStepCore(EpisodeCore):
    """An :class:`EpisodeCore` whose ``step`` runs one compiled kernel (the BEV and
    Volt cores): what that step made is kept, and the views built from it on demand.

    The step stores ``self._made = (state, k, observation, now block)``, the
    observation and the (time, speed, ambient) rows it computed for the next sample,
    and ``self.__dict__["_physics_blocks"]``, the raw output blocks; ``observe`` and
    ``cycle_info`` read the former while the state and sample index are still those
    objects, and ``_last_physics`` builds (demand, controls, result) from the latter
    on first access (:meth:`physics_from_blocks`, most steps are never asked).
    """

    # the hooks the compiled step computes in one call (set by each core's class)
    _STEP_HOOKS: tuple[str, ...] = ()
    # those hooks as the core's class defines them (:meth:`fuse_hooks`)
    _FUSED: dict = {}

    @classmethod
    def fuse_hooks(cls, extra: tuple[str, ...] = ()) -> None:
        """Record the class's own ``_STEP_HOOKS`` (and ``extra`` hooks the compiled
        observation fuses): what the compiled kernels compute in their place."""
        cls._FUSED = {name: getattr(cls, name) for name in cls._STEP_HOOKS + extra}

    def _hooks_are_fused(self, names) -> bool:
        """Whether the hooks ``names`` are the core's own (what the compiled step fuses):
        not replaced on the instance, on the class or in a subclass."""
        cls = type(self)
        return not any(n in self.__dict__ or getattr(cls, n) is not self._FUSED[n]
                       for n in names)

    def _needs_hooks_step(self, speeds, ends) -> bool:
        """True where ``step`` must take the hooks' composition (:meth:`EpisodeCore.step`)
        instead of the compiled call: outside speeds or episode ends (the platoon's
        followers), or a replaced hook (e.g. agents.harness recording physics_step)."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        if speeds is not None or ends is not None or not self._hooks_are_fused(self._STEP_HOOKS):
            self._made = None
            return True
        return False

    @abstractmethod
    def physics_from_blocks(self, blocks) -> tuple:
        """(demand, controls, result) of the last step from its output blocks."""

    @property
    def _last_physics(self):
        blocks = self.__dict__.get("_physics_blocks")
        if blocks is not None:
            self._last_physics = self.physics_from_blocks(blocks)
        return self.__dict__.get("_last_physics_value")

    @_last_physics.setter
    def _last_physics(self, value) -> None:
        self.__dict__["_last_physics_value"] = value
        self.__dict__["_physics_blocks"] = None

    def _made_by_step(self):
        """(observation, now block) the last compiled step made, if they still hold."""
        made = getattr(self, "_made", None)
        if made is None or made[0] is not self.state or made[1] is not self.k:
            return None
        return made[2], made[3]

    def cycle_info(self) -> dict[str, np.ndarray]:
        made = self._made_by_step()
        if made is None:
            return super().cycle_info()
        now = made[1]
        return {"time_s": now[0].copy(), "speed_mps": now[1].copy(), "ambient_c": now[2].copy(),
                "episode_step": self.episode_step.copy(),
                "cycle": self._cycle_name_array[self.cycle_index]}

    def reset_envs(self, indices, options=None, segment=None) -> None:
        self._made = None  # what step() made no longer holds
        super().reset_envs(indices, options, segment=segment)

    def _route_columns(self, obs: np.ndarray, bounds: np.ndarray, n_route: int) -> None:
        """Fill the route-preview columns of ``obs`` (clipped into ``bounds``) after a
        compiled observation, which leaves them to the caller."""
        if n_route:
            obs[:, -n_route - 1:] = np.clip(self.route_features(), bounds[0, -n_route - 1:],
                                            bounds[1, -n_route - 1:])
