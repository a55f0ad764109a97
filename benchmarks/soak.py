"""Soak benchmark: every evgym env and action mode, random actions, checked every step.

Run from the repository root::

    python benchmarks/soak.py                 # 1,000,000 steps per env and mode
    python benchmarks/soak.py --quick         # 20,000 steps per env and mode (smoke run)
    python benchmarks/soak.py --steps 200000 --envs evgym/VoltPHEV-v0 --json soak.json

For each registered id (``evgym/BoltBEV-v0``, ``evgym/Bolt2Speed-v0``,
``evgym/VoltPHEV-v0``) and each of its action modes, a native vector env
(``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``, ``--num-envs``
rows) is stepped with seeded ``action_space.sample()`` actions until ``--steps``
env steps (rows x vector steps, autoreset steps not counted) have been taken.
Every episode is a trip of ``--chain`` bundled cycles driven back to back (udds,
hwfet, us06, wltc3b in rotation; each row draws one of the rotations), so the
vehicle's state (SOC, temperatures, gear, mode, engine) carries across each cycle
boundary; episodes start from an SOC drawn in the battery's usable window and an
ambient drawn in -10..40 degC, and end at the trip's end (truncated) or when the
battery is empty (terminated), after which the row starts a new trip. The Volt
starts cold (``cold_start=True``: coolant and catalyst at ambient).

Checked on every step that counts (the held-speed steps that the vector env
discards at an autoreset are left out):

- NaN / inf: the observation, the reward, every numeric ``info`` entry (the reward
  terms too) and every field of the physics' step result;
- crashes: any exception out of ``reset`` or ``step`` (the run of that env and mode
  stops there and reports it);
- component limits, from the physics' step result (the env core's read-only hook
  ``EpisodeCore.last_step_physics``) against the vehicle's parameters: battery
  current, terminal power, terminal voltage and SOC; each machine's speed, torque
  and mechanical power; the Volt engine's speed, torque and brake power. A value
  counts as over its limit when it exceeds it by more than
  ``LIMIT_RTOL x |limit| + LIMIT_ATOL`` (in the quantity's unit);
- the energy audit of each episode (docs/design.md "Energy audit", the terms of
  ``evgym.simulate``): sum(sources) - sum(sinks) over the episode, relative to the
  energy entering (positive part of the audit-scale signals), within
  ``AUDIT_TOL``. Episodes still open when the steps run out are audited too.

It prints one progress line per tenth of each run, then a table per env and mode,
and exits 1 if anything failed (0 otherwise). ``--json PATH`` writes the figures,
the tolerances and up to ``--examples`` examples of each kind of failure.
Only the bundled vehicles and cycles are used (nothing from ../shared).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

# Make ``agents`` importable when the script is run from anywhere (the envs' built-in
# rules live there).
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import evgym  # noqa: E402, F401  (registers the ids)
from evgym.cycles import cycle_from_arrays, load_cycle  # noqa: E402
from evgym.envs import ENV_IDS  # noqa: E402
from evgym.simulate import (  # noqa: E402
    AUDIT_SINKS,
    BEV_AUDIT_SCALE,
    BEV_AUDIT_SOURCES,
    VOLT_AUDIT_SCALE,
)
from evgym.testing import action_modes  # noqa: E402
from evgym.vehicles.bev import BEVParams  # noqa: E402
from evgym.vehicles.volt import VOLT_AUDIT_SINKS, VOLT_AUDIT_SOURCES, VoltParams  # noqa: E402

# Tolerances (ours). Limits: the physics clips to its limits exactly, so anything
# beyond rounding is a defect; 1e-9 relative is far above float64 rounding (~1e-16)
# and far below any physical meaning. The absolute part keeps limits at 0 (e.g. the
# engine's least torque) from failing on rounding.
LIMIT_RTOL = 1e-9
LIMIT_ATOL = 1e-9
# Audit: the balance closes per step up to float64 rounding (the suite checks whole
# cycles at 0.005, tests/test_energy_audit.py); 1e-9 of the energy entering is
# rounding-level for episodes of ~1e3-1e5 steps.
AUDIT_TOL = 1e-9
AUDIT_FLOOR_J = 1e-9 * 3600.0  # the audit's normaliser floor, as SimResult (1e-9 Wh)

DEFAULT_STEPS = 1_000_000
QUICK_STEPS = 20_000
DEFAULT_NUM_ENVS = 128
QUICK_NUM_ENVS = 64
DEFAULT_CHAIN = 4
CYCLES = ("udds", "hwfet", "us06", "wltc3b")
AMBIENT_RANGE_C = (-10.0, 40.0)
INIT_SOC_MARGIN = 0.02  # episodes start at least this far above soc_min


# --------------------------------------------------------------------------- trips


def chained_trips(names=CYCLES, chain: int = DEFAULT_CHAIN):
    """One DriveCycle per rotation of ``names``: ``chain`` cycles driven back to back.

    Each cycle follows the previous one a step after it ends (both at rest), so a
    trip is a single episode that crosses ``chain - 1`` cycle boundaries. Returns
    (trips, ends): ``ends[j]`` holds the sample index at which each cycle of trip j
    ends.
    """
    if chain < 1:
        raise ValueError(f"chain must be >= 1, got {chain}")
    loaded = [load_cycle(n) for n in names]
    trips, ends = [], []
    for j in range(len(loaded)):
        parts = [loaded[(j + i) % len(loaded)] for i in range(chain)]
        t, v, g, end_idx = [], [], [], []
        t0, n = 0.0, 0
        for c in parts:
            tc = c.time_s - c.time_s[0] + t0
            t.append(tc)
            v.append(c.speed_mps)
            g.append(c.grade)
            n += tc.size
            end_idx.append(n - 1)
            t0 = tc[-1] + c.dt_s
        label = "+".join(c.name for c in parts[:4]) + ("+..." if chain > 4 else "")
        trips.append(cycle_from_arrays(np.concatenate(t), np.concatenate(v),
                                       grade=np.concatenate(g), name=f"trip{j}:{label}"))
        ends.append(np.array(end_idx, dtype=np.int64))
    return trips, ends


# --------------------------------------------------------------------------- checks


@dataclass(frozen=True)
class Limit:
    """A component quantity and the range it must stay in (``unit``: of both)."""

    name: str
    fields: tuple[str, ...]  # result fields; two fields: their product (a power)
    lo: float
    hi: float
    unit: str

    def values(self, result) -> np.ndarray:
        out = np.asarray(getattr(result, self.fields[0]), dtype=float)
        for f in self.fields[1:]:
            out = out * np.asarray(getattr(result, f), dtype=float)
        return out

    def excess(self, values: np.ndarray) -> np.ndarray:
        """How far each value lies outside [lo, hi] (0 inside, signed-free, in ``unit``)."""
        return np.maximum(values - self.hi, 0.0) + np.maximum(self.lo - values, 0.0)

    def violated(self, values: np.ndarray) -> np.ndarray:
        tol_hi = LIMIT_RTOL * abs(self.hi) + LIMIT_ATOL
        tol_lo = LIMIT_RTOL * abs(self.lo) + LIMIT_ATOL
        return (values > self.hi + tol_hi) | (values < self.lo - tol_lo)


def _machine_limits(label: str, prefix: str, m) -> list[Limit]:
    return [
        Limit(f"{label} speed", (f"{prefix}_speed_radps",), -m.max_speed_radps,
              m.max_speed_radps, "rad/s"),
        Limit(f"{label} torque", (f"{prefix}_torque_nm",), -m.peak_torque_nm,
              m.peak_torque_nm, "N*m"),
        Limit(f"{label} power", (f"{prefix}_torque_nm", f"{prefix}_speed_radps"),
              -m.peak_power_w, m.peak_power_w, "W"),
    ]


def component_limits(params) -> list[Limit]:
    """The limits the soak checks for a vehicle (BEVParams or VoltParams)."""
    b = params.battery
    out = [
        Limit("battery current", ("batt_current_a",), -b.max_charge_current_a,
              b.max_discharge_current_a, "A"),
        Limit("battery power", ("batt_power_w",), -b.max_charge_power_w,
              b.max_discharge_power_w, "W"),
        Limit("battery voltage", ("batt_voltage_v",), b.cell_v_min * b.n_series,
              b.cell_v_max * b.n_series, "V"),
        Limit("battery SOC", ("soc",), b.soc_min, b.soc_max, "-"),
    ]
    if isinstance(params, BEVParams):
        return out + _machine_limits("machine", "mot", params.machine)
    if isinstance(params, VoltParams):
        du, e = params.drive_unit, params.engine
        return out + _machine_limits("MGA", "mga", params.mga) + _machine_limits(
            "MGB", "mgb", params.mgb) + [
            Limit("engine speed", ("engine_speed_radps",), 0.0,
                  min(e.max_speed_radps, du.engine_max_speed_radps), "rad/s"),
            Limit("engine torque", ("engine_torque_nm",), du.engine_min_torque_nm,
                  du.engine_max_torque_nm, "N*m"),
            Limit("engine power", ("engine_power_w",), -np.inf, du.engine_max_power_w, "W"),
        ]
    raise TypeError(f"no component limits for {type(params).__name__}")


def audit_terms(params) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """(sources, sinks, scale) trace names of the vehicle's energy audit."""
    if isinstance(params, BEVParams):
        return BEV_AUDIT_SOURCES, AUDIT_SINKS, BEV_AUDIT_SCALE
    if isinstance(params, VoltParams):
        return VOLT_AUDIT_SOURCES, VOLT_AUDIT_SINKS, VOLT_AUDIT_SCALE
    raise TypeError(f"no energy audit for {type(params).__name__}")


def nonfinite_fields(tree, rows: np.ndarray, prefix: str = "") -> list[tuple[str, int]]:
    """``(name, first row)`` of every numeric entry of ``tree`` (a dict, NamedTuple or
    array, nested) with a NaN or inf in ``rows`` (a bool mask over the batch)."""
    out: list[tuple[str, int]] = []
    if isinstance(tree, dict):
        items = tree.items()
    elif isinstance(tree, tuple) and hasattr(tree, "_fields"):
        items = zip(tree._fields, tree, strict=True)
    else:
        arr = np.asarray(tree)
        if arr.dtype.kind not in "fc":
            return out
        if arr.ndim == 0:
            return out if np.isfinite(arr) else [(prefix, -1)]
        bad = ~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1) & rows
        if bad.any():
            out.append((prefix, int(np.flatnonzero(bad)[0])))
        return out
    for key, value in items:
        if isinstance(key, str) and key.startswith("_"):
            continue  # Gymnasium's info masks
        out.extend(nonfinite_fields(value, rows, f"{prefix}.{key}" if prefix else str(key)))
    return out


class EpisodeAudit:
    """Energy audit of each row's current episode, accumulated step by step."""

    def __init__(self, params, num_envs: int):
        self.sources, self.sinks, self.scale = audit_terms(params)
        self.residual_j = np.zeros(num_envs)
        self.entering_j = np.zeros(num_envs)

    def add(self, result, dt_s: float, rows: np.ndarray) -> None:
        """Book one step of ``result`` for the rows in the mask ``rows``."""
        src = sum(np.asarray(getattr(result, k), dtype=float) for k in self.sources)
        snk = sum(np.asarray(getattr(result, k), dtype=float) for k in self.sinks)
        ent = sum(np.maximum(np.asarray(getattr(result, k), dtype=float), 0.0)
                  for k in self.scale)
        self.residual_j += np.where(rows, (src - snk) * dt_s, 0.0)
        self.entering_j += np.where(rows, ent * dt_s, 0.0)

    def close(self, rows: np.ndarray) -> np.ndarray:
        """Relative audit error of the episodes of ``rows`` (mask); starts them afresh."""
        err = self.residual_j[rows] / np.maximum(self.entering_j[rows], AUDIT_FLOOR_J)
        self.residual_j[rows] = 0.0
        self.entering_j[rows] = 0.0
        return err


# --------------------------------------------------------------------------- one run


@dataclass
class RunResult:
    env_id: str
    action_mode: str
    steps: int = 0
    episodes: int = 0
    open_episodes: int = 0
    terminated: int = 0
    cycles_completed: int = 0
    max_cycles_in_episode: int = 0
    nonfinite: int = 0
    crashes: int = 0
    limit_violations: int = 0
    audit_failures: int = 0
    max_abs_audit_error: float = 0.0
    wall_s: float = 0.0
    observed: dict = field(default_factory=dict)  # limit -> observed min/max and its bounds
    violations_by_limit: dict = field(default_factory=dict)
    examples: dict = field(default_factory=lambda: {"nonfinite": [], "crash": [], "limit": [],
                                                    "audit": []})

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.wall_s if self.wall_s > 0 else float("nan")

    @property
    def failed(self) -> bool:
        return bool(self.nonfinite or self.crashes or self.limit_violations
                    or self.audit_failures)

    def to_json(self) -> dict:
        return {**{k: v for k, v in self.__dict__.items()}, "steps_per_s": self.steps_per_s,
                "failed": self.failed}


def _where(info: dict, row: int, vstep: int) -> dict:
    return {"vector_step": vstep, "row": row, "cycle": str(info["cycle"][row]),
            "time_s": float(info["time_s"][row]), "episode_step": int(info["episode_step"][row])}


def soak_one(env_id: str, mode: str, *, steps: int, num_envs: int, chain: int, seed: int,
             max_examples: int, progress=print) -> RunResult:
    """Soak one env id and action mode; returns its counts (never raises for the env)."""
    out = RunResult(env_id, mode)
    t_start = time.perf_counter()

    def crash(stage: str, exc: BaseException, vstep: int) -> RunResult:
        out.crashes += 1
        tb = traceback.extract_tb(exc.__traceback__)
        last = f"{tb[-1].filename}:{tb[-1].lineno}" if tb else "?"
        out.examples["crash"].append({"stage": stage, "vector_step": vstep,
                                      "error": f"{type(exc).__name__}: {exc}", "at": last})
        out.wall_s = time.perf_counter() - t_start
        return out

    trips, ends = chained_trips(CYCLES, chain)
    kwargs = {"action_mode": mode, "cycles": trips, "ambient_c": AMBIENT_RANGE_C}
    if env_id == "evgym/VoltPHEV-v0":
        kwargs["cold_start"] = True
    try:
        probe = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point",
                             **kwargs)
        params = getattr(probe, "unwrapped", probe).core.params
        probe.close()
        b = params.battery
        kwargs["init_soc"] = (b.soc_min + INIT_SOC_MARGIN, b.soc_max)
        env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                           **kwargs)
        core = getattr(env, "unwrapped", env).core
        limits = component_limits(params)
        audit = EpisodeAudit(params, num_envs)
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
    except Exception as exc:  # any failure to build or reset the env is a crash
        return crash("make/reset", exc, 0)

    seen_lo = {lim.name: np.inf for lim in limits}  # observed range of each quantity
    seen_hi = {lim.name: -np.inf for lim in limits}
    restart = np.zeros(num_envs, dtype=bool)  # rows the coming step autoresets
    next_report = steps / 10
    t_run = time.perf_counter()
    vstep = 0
    while out.steps < steps:
        vstep += 1
        actions = env.action_space.sample()
        try:
            obs, reward, terminated, truncated, info = env.step(actions)
        except Exception as exc:  # a crash: stop this env and mode here
            return crash("step", exc, vstep)
        rows = ~restart  # the rows whose step counts
        demand, _, result = core.last_step_physics()
        out.steps += int(rows.sum())

        # NaN / inf
        bad = nonfinite_fields({"obs": obs, "reward": reward, "info": info}, rows)
        bad += nonfinite_fields({"result": result}, rows)
        if bad:
            out.nonfinite += len(bad)
            for name, row in bad[: max(0, max_examples - len(out.examples["nonfinite"]))]:
                out.examples["nonfinite"].append({"quantity": name, **_where(info, max(row, 0),
                                                                             vstep)})

        # component limits
        for lim in limits:
            v = lim.values(result)
            if rows.any():
                seen_lo[lim.name] = min(seen_lo[lim.name], float(np.nanmin(v[rows])))
                seen_hi[lim.name] = max(seen_hi[lim.name], float(np.nanmax(v[rows])))
            over = lim.violated(v) & rows
            if over.any():
                n = int(over.sum())
                out.limit_violations += n
                out.violations_by_limit[lim.name] = out.violations_by_limit.get(lim.name, 0) + n
                exc_ = lim.excess(v)
                for row in np.flatnonzero(over):
                    if len(out.examples["limit"]) >= max_examples:
                        break
                    bound = lim.hi if v[row] > lim.hi else lim.lo
                    out.examples["limit"].append({
                        "quantity": lim.name, "value": float(v[row]), "limit": float(bound),
                        "unit": lim.unit, "excess": float(exc_[row]),
                        "relative_excess": float(exc_[row] / max(abs(bound), 1e-300)),
                        **_where(info, int(row), vstep)})

        # energy audit, closed at each episode end
        audit.add(result, float(demand.dt_s), rows)
        done = (terminated | truncated) & rows
        if done.any():
            err = audit.close(done)
            out.episodes += int(done.sum())
            out.terminated += int((terminated & rows).sum())
            for row in np.flatnonzero(done):
                n_cyc = int(np.searchsorted(ends[core.cycle_index[row]], core.k[row],
                                            side="right"))
                out.cycles_completed += n_cyc
                out.max_cycles_in_episode = max(out.max_cycles_in_episode, n_cyc)
            _audit_check(out, err, np.flatnonzero(done), info, vstep, max_examples)
        restart = terminated | truncated

        if out.steps >= next_report or out.steps >= steps:
            next_report += steps / 10
            el = time.perf_counter() - t_run
            progress(f"  {env_id} [{mode}] {out.steps:>9,d} steps  {out.steps / el:>8,.0f} "
                     f"steps/s  episodes {out.episodes}  failures "
                     f"{out.nonfinite + out.crashes + out.limit_violations + out.audit_failures}")

    # episodes still open: audit what they drove (their rows are not restarting)
    open_rows = ~restart
    if open_rows.any():
        err = audit.close(open_rows)
        out.open_episodes = int(open_rows.sum())
        for row in np.flatnonzero(open_rows):
            out.cycles_completed += int(np.searchsorted(ends[core.cycle_index[row]],
                                                        core.k[row], side="right"))
        _audit_check(out, err, np.flatnonzero(open_rows), info, vstep, max_examples)
    env.close()
    out.observed = {lim.name: {"min": seen_lo[lim.name], "max": seen_hi[lim.name],
                               "lo": lim.lo, "hi": lim.hi, "unit": lim.unit} for lim in limits}
    out.wall_s = time.perf_counter() - t_start
    return out


def _audit_check(out: RunResult, err: np.ndarray, rows: np.ndarray, info: dict, vstep: int,
                 max_examples: int) -> None:
    if err.size:
        out.max_abs_audit_error = max(out.max_abs_audit_error, float(np.max(np.abs(err))))
    bad = ~(np.abs(err) <= AUDIT_TOL)  # NaN fails too
    out.audit_failures += int(bad.sum())
    for e, row in zip(err[bad], rows[bad], strict=True):
        if len(out.examples["audit"]) >= max_examples:
            break
        out.examples["audit"].append({"relative_error": float(e), **_where(info, int(row),
                                                                           vstep)})


# --------------------------------------------------------------------------- main


def _finite_or_none(tree):
    """``tree`` with every non-finite float as None (JSON has no NaN or inf)."""
    if isinstance(tree, dict):
        return {k: _finite_or_none(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [_finite_or_none(v) for v in tree]
    if isinstance(tree, float) and not np.isfinite(tree):
        return None
    return tree


def print_table(results: list[RunResult]) -> None:
    head = (f"{'env':<22} {'mode':<11} {'steps':>9} {'episodes':>8} {'empty':>5} "
            f"{'cycles':>6} {'NaN/inf':>7} {'crash':>5} {'limit':>5} {'audit':>5} "
            f"{'max|audit|':>10} {'steps/s':>8} {'wall s':>7}")
    print(head)
    print("-" * len(head))
    for r in results:
        print(f"{r.env_id:<22} {r.action_mode:<11} {r.steps:>9,d} {r.episodes:>8,d} "
              f"{r.terminated:>5,d} {r.cycles_completed:>6,d} {r.nonfinite:>7d} "
              f"{r.crashes:>5d} {r.limit_violations:>5d} {r.audit_failures:>5d} "
              f"{r.max_abs_audit_error:>10.1e} {r.steps_per_s:>8,.0f} {r.wall_s:>7.1f}")


def print_reached(results: list[RunResult], share: float = 0.999) -> None:
    """Which limits the random actions drove the components to (within 0.1 %)."""
    print(f"\nlimits reached (observed within {100 * (1 - share):g} % of the bound):")
    for r in results:
        hit = []
        for name, o in r.observed.items():
            sides = [side for side, ok in (
                ("hi", np.isfinite(o["hi"]) and o["hi"] > 0 and o["max"] >= share * o["hi"]),
                ("lo", np.isfinite(o["lo"]) and o["lo"] < 0 and o["min"] <= share * o["lo"]))
                if ok]
            if sides:
                hit.append(f"{name} {'/'.join(sides)}")
        print(f"  {r.env_id} [{r.action_mode}]: {', '.join(hit) or 'none'}")


def print_failures(results: list[RunResult]) -> None:
    for r in results:
        if not r.failed:
            continue
        print(f"\n{r.env_id} [{r.action_mode}]:")
        if r.violations_by_limit:
            print("  limit violations by quantity: "
                  + ", ".join(f"{k} {v}" for k, v in r.violations_by_limit.items()))
        for kind, rows in r.examples.items():
            for ex in rows:
                print(f"  {kind}: " + ", ".join(f"{k}={v:.6g}" if isinstance(v, float)
                                                 else f"{k}={v}" for k, v in ex.items()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=None,
                    help=f"env steps per env and mode (default {DEFAULT_STEPS:,}; "
                         f"--quick {QUICK_STEPS:,})")
    ap.add_argument("--quick", action="store_true", help="smoke run: few steps, fewer envs")
    ap.add_argument("--num-envs", type=int, default=None,
                    help=f"rows of the vector env (default {DEFAULT_NUM_ENVS}; "
                         f"--quick {QUICK_NUM_ENVS})")
    ap.add_argument("--chain", type=int, default=DEFAULT_CHAIN,
                    help="cycles chained into one trip (episode), default %(default)s")
    ap.add_argument("--envs", default=",".join(ENV_IDS),
                    help="comma-separated env ids (default: all registered evgym ids)")
    ap.add_argument("--modes", default=None,
                    help="comma-separated action modes to keep (default: every mode)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--examples", type=int, default=5,
                    help="examples kept per kind of failure and env/mode (default 5)")
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH")
    args = ap.parse_args(argv)
    steps = args.steps if args.steps is not None else (QUICK_STEPS if args.quick
                                                       else DEFAULT_STEPS)
    num_envs = args.num_envs if args.num_envs is not None else (
        QUICK_NUM_ENVS if args.quick else DEFAULT_NUM_ENVS)
    if steps < 1 or num_envs < 1 or args.chain < 1:
        ap.error("--steps, --num-envs and --chain must be positive")
    env_ids = [e.strip() for e in args.envs.split(",") if e.strip()]
    keep_modes = None if args.modes is None else {m.strip() for m in args.modes.split(",")}

    print(f"evgym soak: {steps:,} steps per env and mode, {num_envs} envs, trips of "
          f"{args.chain} chained cycles ({', '.join(CYCLES)} in rotation), seed {args.seed}")
    print(f"tolerances: limits {LIMIT_RTOL:g} x |limit| + {LIMIT_ATOL:g} (quantity's unit); "
          f"energy audit |error| <= {AUDIT_TOL:g} of the energy entering, per episode")
    print(f"numpy {np.__version__}, gymnasium {gym.__version__}, Python "
          f"{platform.python_version()}, {platform.machine()}", flush=True)
    results: list[RunResult] = []
    skipped: list[str] = []
    t0 = time.perf_counter()
    for env_id in env_ids:
        if env_id not in gym.registry:
            skipped.append(f"{env_id}: not registered")
            print(f"skipped: {env_id} is not registered by `import evgym`")
            continue
        modes = action_modes(env_id) or (None,)
        for mode in modes:
            if keep_modes is not None and mode not in keep_modes:
                continue
            print(f"{env_id} [{mode}]", flush=True)
            results.append(soak_one(env_id, mode, steps=steps, num_envs=num_envs,
                                    chain=args.chain, seed=args.seed,
                                    max_examples=args.examples,
                                    progress=lambda s: print(s, flush=True)))
    wall = time.perf_counter() - t0
    print()
    print_table(results)
    print("\nepisodes: ended at the trip's end or battery empty (open ones at the end are "
          "audited too, not counted); empty: ended with the battery empty; cycles: complete "
          "cycles driven (chained in trips, the state carried across each boundary)")
    print(f"Total wall time {wall:.1f} s.")
    print_reached(results)
    print_failures(results)
    failed = any(r.failed for r in results)
    print("\nsoak: " + ("FAILED" if failed else "all clean"))
    if args.json:
        payload = {
            "command": " ".join(["python", "benchmarks/soak.py", *(argv if argv is not None
                                                                   else sys.argv[1:])]),
            "steps_per_env_mode": steps, "num_envs": num_envs, "chain": args.chain,
            "cycles": list(CYCLES), "seed": args.seed, "ambient_c": list(AMBIENT_RANGE_C),
            "tolerances": {"limit_rtol": LIMIT_RTOL, "limit_atol": LIMIT_ATOL,
                           "audit_tol": AUDIT_TOL},
            "wall_s": wall, "skipped": skipped, "failed": failed,
            "results": [r.to_json() for r in results],
        }
        Path(args.json).write_text(json.dumps(_finite_or_none(payload), indent=2) + "\n")
        print(f"wrote {args.json}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
