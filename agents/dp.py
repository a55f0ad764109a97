"""Dynamic-programming optimum on a known cycle: Volt charge sustaining, BEV gear/regen.

The DP uses the same batched physics as the envs (``volt_step`` / ``bev_step``): the
whole grid of states x controls of a time step (of 24 time steps, in fact) is one
batched physics call, the recursion runs backward over the cycle with linear
interpolation of the cost-to-go in SOC, and a forward pass through the *exact*
physics, from the true initial state, picks at each step the control of least
stage cost + interpolated cost-to-go. Replaying that action sequence through the
env reproduces the forward pass bit for bit (same physics, same state); the gap
between the DP's value (``cost_g``) and the replayed cost is the modelling error
of the backward pass: SOC interpolation, and the fills below.

Public API
----------
:func:`dp_volt_cs` ``(params, cycle, ...) -> VoltDPResult``
    Volt, charge sustaining, warm engine. Cost: grams of fuel, every fuel penalty
    included; final SOC pinned at the target by the terminal cost.
:func:`dp_bev` (alias :func:`dp_bolt2`) ``(params, cycle, ...) -> BEVDPResult``
    BEV gear and regen fraction. Cost: battery terminal energy (J) + the env's
    shift penalty and unmet-demand penalty in J, i.e. minus the env's return x 1e4.
:class:`DPAgent`, registered as ``dp`` (``dp:coarse`` / ``dp:fine`` pick a preset)
    Plans for the episode the env runs, on its first ``act`` (solutions cached by
    vehicle, demands, initial state and settings), then replays the actions.
:class:`VoltDPPolicy` ``(params, result)``
    The Volt DP's decision rule from any state at any step of its cycle (a result
    solved with ``keep_tables=True``): the forward pass's choice, for a batch of
    states; an expert for imitation learning (``benchmarks/volt_dp_imitation.py``).
:func:`default_grid_problem` ``(params, soc0)``: why the default SOC grid cannot
    serve a start at ``soc0`` (a charge-depleting one), or None.
:func:`dp_settings` ``(preset, vehicle)``: the grid presets below.
:class:`CycleDemands`: per-step demand arrays from a cycle or from an env's core.

Volt model (backward pass)
--------------------------
State: SOC grid x *previous control class*. A class is what the previous step did:
EV1, EV2, or (ER mode, power level) for LER/FER/HER: ``2 + 3 L`` classes (35 with
the env's 11 power levels). It holds engine on/off (cranking penalty, spin-up on a
start), the previous mode (the mode-switch pump spike, an optional
``switch_cost_g``) and the previous engine operating point. The last is needed:
the transient fuel penalty (MVEM map: 0.1-1 g per change of operating point, ~5 %
of the rule-based supervisor's UDDS fuel) and the engine spin-up energy in LER/HER
(0.13 kg m^2: up to ~20 kJ per jump) depend on it: a DP that saw only on/off would
leave them out of its value while the replay pays them.

Controls: EV1, EV2 and LER/FER/HER x ``n_power_levels`` levels ``j / (L - 1) x
75 kW`` (the env's ``"mode+power"`` levels; an EV mode with any level is one
control, so 35 distinct controls instead of 5 x 11), regen fraction 1 (as the env).

Stage cost: fuel (g, cranking / transient / catalyst / cold-start penalties
included) + unmet demand at 10 x its J1711 fuel equivalent (the env's weight) +
``switch_cost_g`` per mode switch (default 0) + 1e6 g where the control is
infeasible: demand unmet by more than 1 W, or SOC down to ``soc_min`` (where the
env terminates). Controls the drive unit clips (engine torque reduced so the
machines can react it, ...) are allowed: the env allows them, and the physics
books what they really do.

Separable evaluation (what makes it fast). Per step the physics runs for

1. every SOC node x control from a *held* previous state (the same control class,
   engine already at the point the control holds at this step: no switch, start,
   transient or inertia): ``S x C`` points;
2. every (previous class, control) pair at one reference SOC (the target), from
   the operating point the previous class left at the end of the previous step
   (from a held run at the reference SOC): ``C x C`` points.

The stage of (SOC, class, control) is (1) at that SOC plus the pair's difference
to (1) at the reference SOC, in cost and in next SOC: a start, a switch, a
transient or a spin-up barely depend on SOC. At the reference SOC it is the full
physics. The class's operating point is the held one; after a start straight into
a high power level that the engine cannot reach within the step the true point
differs, and the next step's transient is then off (rare with 11 levels).

Fills (state the backward pass does not track; the forward pass and the replay use
the true state). Pass 1: battery RC voltages 0 (the RC polarisation loss is not
seen), battery temperature at its initial value (UDDS warms it ~0.4 K), coolant at
the thermostat and catalyst at the warm-start value (a long EV stretch that cools
the catalyst below light-off is paid in the replay: ~1-3 g on UDDS), time since
the last switch long (the pump spike's tail, ~0.004 g per switch, is not seen).
Pass n > 1 fills all of them per step from pass n - 1's forward trajectory
(``passes=2`` is :func:`dp_volt_cs`'s default, the ``dp`` agent runs three). The
iteration is not always settled after two (docs/dp.md, grid table): at 61 nodes
the replayed SOC-corrected cost on UDDS goes from 334.5 g (one pass) to 332.9 g
(two) and 332.8 g (three); at 121 nodes the second pass's plan ends at SOC 0.166,
off the first pass's path and so off its fills, and costs 335.6 g (replay 0.93 %
above the value), the third comes back to 332.4 g at SOC 0.1695 (replay 0.50 %
below the value). On HWFET and US06 the third pass moves the result by 0.01 g or
less.

Terminal cost (``terminal``): ``"costate"`` (default): pass 1 charges the deficit
below the target at 2 x the SAE J1711 fuel equivalent (``"constraint"``), each
later pass the marginal value of SOC the pass before found, lambda = -dJ0/dSOC at the
initial SOC (0.83 / 0.79 / 0.79 x the J1711 rate on UDDS/HWFET/US06 with the `dp`
agent's grid), with slopes lambda x 1.25 below and lambda x 0.75 above the
target: the kink that interpolation smears is small, but the run can still end
below the target (two passes of 121 nodes on UDDS: SOC 0.166; with the ``dp``
agent's three: 0.1695 on UDDS, within 0.01 % of the target on HWFET and US06).
``"constraint"``: ``terminal_factor`` (2) x the J1711 equivalent of the deficit,
no credit above. ``"soc-corrected"``: the J1711 equivalent both ways (the DP then
minimises SOC-corrected fuel itself -- and charges to the top of the grid: the
engine -> battery path is better than the correction's 0.30, see docs/dp.md).
Results report ``fuel_g``, ``final_soc`` and ``soc_corrected_fuel_g`` (SAE J1711
style, :func:`evgym.simulate.soc_corrected_fuel_g`, as the harness computes it).

BEV model
---------
State: gear (a shift costs its rotor synchronisation energy + the env's shift
penalty). Controls: gear x regen fraction levels (``"gear"`` action mode: full
regen only). Stage cost: the env's reward terms x -1e4 J. SOC is not a state: a
BEV's consumption depends on SOC only through the pack's OCV and resistance (the
60 kWh Bolt pack uses ~2-3 % SOC on UDDS; consumption changes by well under 0.1 %
over that), so the backward pass fills the battery state with a nominal
trajectory: the initial SOC with RC 0 in pass 1, pass 1's forward trajectory in
pass 2 (default), after which value and replay agree to ~1e-12.

Grids, presets, timings
-----------------------
Default SOC window [soc_min, target + 0.04] = [0.15, 0.21] (up to init SOC + 0.02;
refused beyond twice that width, a charge-depleting start: pass ``soc_grid``), the
target and the initial SOC always nodes. Presets (:func:`dp_settings`):
``coarse`` 31 nodes, 1 pass (tests, smoke runs); ``medium`` 61 nodes, 2 passes
(:func:`dp_volt_cs`'s default: the imitation's expert, the training reward's
costate); ``fine`` 121 nodes, 3 passes (the ``dp`` agent's default, the reference
of the harness and ``evgym benchmark``: its replay is within 1 % of its value on
UDDS, HWFET and US06: -0.50 / -0.18 / -0.17 %). Measured with another job on the
other core: UDDS (1369 steps) 22 s at 61 nodes and 2 passes, 57 s at 121 and 3;
HWFET 31 s, US06 24 s at 121 and 3; the BEV DP 1-3 s per cycle. Cost vs grid
size, replay gaps and the DP costs on UDDS/HWFET/US06 are tabulated in
``docs/dp.md``.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from evgym.agents.protocol import Agent, register_agent
from evgym.physics.battery import BatteryState
from evgym.physics.compiled import clip, kernel, run_rows
from evgym.simulate import soc_corrected_fuel_g, soc_fuel_equivalent_g
from evgym.vehicles.bev import (
    BEVControls,
    BEVParams,
    BEVState,
    StepDemand,
    bev_step,
    feasible_gear,
)
from evgym.vehicles.bev import initial_state as bev_initial_state
from evgym.vehicles.rows import map_rows, repeat_rows, take_rows
from evgym.vehicles.volt import (
    ENGINE_TO_BATTERY_EFFICIENCY,
    EV1,
    EV2,
    FER,
    HER,
    LER,
    VoltControls,
    VoltParams,
    VoltState,
    engine_request,
    volt_step,
    warm_state,
)
from evgym.vehicles.volt import initial_state as volt_initial_state

BIG_G = 1.0e6  # cost of an infeasible stage (g); finite so that ties still rank by fuel
UNMET_TOL_W = 1.0  # demand unmet by more than this makes a control infeasible
TERMINAL_CONSTRAINT_FACTOR = 2.0  # x J1711 fuel equivalent below the target SOC
UNMET_FACTOR = 10.0  # unmet energy costs 10 x its fuel equivalent (the env's weight)
CHUNK_STEPS = 24  # time steps per batched physics call of the backward pass
#: the fewest SOC nodes of a backward stage a thread takes (ASSUMPTION, measured by
#: us: a node costs about 15 us on the benchmark's grid, a thread hand-over 27-66 us)
STAGE_ROWS_PER_THREAD = 16

VOLT_ER_MODES = (LER, FER, HER)
# The default SOC grid spans [soc_min, target + 0.04] (0.15..0.21 on the Volt); an
# initial SOC above it widens it to init + 0.02 with the same node count. Beyond twice
# the charge-sustaining width (init SOC > 0.25 on the Volt) the nodes are too far apart
# for the result to be an optimum (from SOC 0.9: 0.013 SOC, and the DP used 3 % more
# battery energy than the rule-based supervisor on 300 s of UDDS), so it refuses.
DEFAULT_GRID_WIDEN_LIMIT = 2.0


def dp_settings(preset: str = "medium", vehicle: str = "volt") -> dict:
    """Keyword arguments of :func:`dp_volt_cs` (``vehicle="volt"``) or :func:`dp_bev`
    (``"bev"``) for a grid preset.

    Volt: ``coarse`` 31 SOC nodes, one pass (tests and smoke runs: a few % pessimistic
    value on short cycles); ``medium`` 61 nodes, two passes (``dp_volt_cs``'s
    default); ``fine`` 121 nodes, three passes (the ``dp`` agent's default). BEV:
    ``coarse`` one pass, else two.
    """
    presets = {"coarse": {"n_soc": 31, "passes": 1}, "medium": {"n_soc": 61, "passes": 2},
               "fine": {"n_soc": 121, "passes": 3}}
    if preset not in presets:
        raise ValueError(f"preset must be one of {list(presets)}, got {preset!r}")
    if vehicle not in ("volt", "bev"):
        raise ValueError(f"vehicle must be 'volt' or 'bev', got {vehicle!r}")
    if vehicle == "bev":
        return {"passes": 1 if preset == "coarse" else 2}
    return dict(presets[preset])


# --------------------------------------------------------------------------- demands


class CycleDemands(NamedTuple):
    """Per-step demand of one episode: arrays of length ``n_steps`` and ``dt_s``."""

    v0_mps: np.ndarray
    v1_mps: np.ndarray
    grade: np.ndarray
    ambient_c: np.ndarray
    dt_s: float
    name: str = "cycle"

    @property
    def n_steps(self) -> int:
        return int(self.v0_mps.size)

    @classmethod
    def from_cycle(cls, cycle, ambient_c: float | None = None,
                   default_ambient_c: float = 20.0) -> CycleDemands:
        """As :func:`evgym.simulate.cycle_demands`: ``ambient_c`` overrides the cycle's
        ambient column; without either, ``default_ambient_c``."""
        steps = cycle.step_arrays()
        dt = float(np.median(steps["dt_s"]))
        if not np.allclose(steps["dt_s"], dt):
            raise ValueError(f"cycle {cycle.name!r} is not uniformly sampled; resample it")
        n = steps["v0_mps"].size
        amb = steps.get("ambient_c")
        if ambient_c is not None or amb is None:
            amb = np.full(n, default_ambient_c if ambient_c is None else float(ambient_c))
        return cls(steps["v0_mps"], steps["v1_mps"], steps["grade"], np.asarray(amb, float),
                   dt, cycle.name)

    @classmethod
    def from_core(cls, core, i: int = 0, max_steps: int | None = None) -> CycleDemands:
        """The demands env ``i`` of an :class:`~evgym.envs.core.EpisodeCore` will see,
        from its current sample to the end of its episode (as ``demand_at``), or the
        first ``max_steps`` of them."""
        c, k, end = int(core.cycle_index[i]), int(core.k[i]), int(core.end[i])
        last = end if max_steps is None else min(end, k + max(int(max_steps), 0))
        ks = np.arange(k, last)
        k1 = np.minimum(ks + 1, end)
        amb_const = float(core.amb_const[i])
        if np.isnan(amb_const):
            amb = 0.5 * (core._amb[c, ks] + core._amb[c, k1])
        else:
            amb = np.full(ks.size, amb_const)
        return cls(core._speed[c, ks].copy(), core._speed[c, k1].copy(),
                   0.5 * (core._grade[c, ks] + core._grade[c, k1]), amb, float(core.dt_s),
                   core.cycle_names[c])

    def at(self, ks, batch: int) -> StepDemand:
        """StepDemand for steps ``ks`` (array), each repeated ``batch`` times (k-major)."""
        ks = np.asarray(ks)

        def rep(a):
            return np.repeat(np.asarray(a)[ks], batch)

        return StepDemand(rep(self.v0_mps), rep(self.v1_mps), rep(self.grade),
                          rep(self.ambient_c), self.dt_s)

    def digest(self) -> str:
        h = hashlib.sha1()
        for a in (self.v0_mps, self.v1_mps, self.grade, self.ambient_c):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        h.update(repr(self.dt_s).encode())
        return h.hexdigest()


def _as_demands(cycle, ambient_c, default_ambient_c) -> CycleDemands:
    if isinstance(cycle, CycleDemands):
        return cycle
    if isinstance(cycle, str):
        from evgym.cycles import load_cycle

        cycle = load_cycle(cycle)
    return CycleDemands.from_cycle(cycle, ambient_c, default_ambient_c)


def _interp_columns(grid: np.ndarray, table: np.ndarray, q: np.ndarray, col: np.ndarray,
                    nearest: bool = False) -> np.ndarray:
    """table[:, col] interpolated linearly in SOC at q (clamped at the grid ends).

    ``table`` (S, P); ``q`` any shape, ``col`` broadcastable to it (column index).
    """
    s = grid.size
    i = np.clip(np.searchsorted(grid, q, side="right") - 1, 0, s - 2)
    lo, hi = grid[i], grid[i + 1]
    w = np.clip((q - lo) / (hi - lo), 0.0, 1.0)
    col = np.broadcast_to(col, q.shape)
    if nearest:
        j = np.where(w >= 0.5, i + 1, i)
        return table[j, col]
    return (1.0 - w) * table[i, col] + w * table[i + 1, col]


@kernel
def _volt_stage_min_k(grid, j_next, socn_st, dsoc, cost_st, dcost, bad_st, bad_p,
                      soc_floor: float, big_g: float, nearest: bool, j_now, lo: int,
                      hi: int) -> None:
    """One backward stage of the Volt DP, fused, for the SOC nodes ``lo``..``hi - 1``
    (:func:`~evgym.physics.compiled.run_rows` splits them over threads): for SOC node
    ``a``, previous control ``b`` and control ``c``, the next SOC ``socn_st[a, c] +
    dsoc[b, c]``, the cost-to-go there (:func:`_interp_columns` of column ``c`` of
    ``j_next``) and the pair's infeasibility; ``j_now[a, b]`` is the least total over
    ``c``.

    The same operations in the same order, element by element, as the numpy form in
    the comment of :func:`_volt_backward`, so the tables are bitwise equal to it,
    without its (S, C', C) temporaries (most of the DP's time outside the physics).
    """
    s = grid.shape[0]
    for a in range(lo, hi):
        for b in range(dsoc.shape[0]):
            best = np.inf
            nan = False
            for c in range(dsoc.shape[1]):
                q = socn_st[a, c] + dsoc[b, c]
                if q != q:  # searchsorted puts NaN after every node
                    i = s - 2
                else:
                    lo_i, hi_i = 0, s  # count the nodes <= q (searchsorted "right")
                    while lo_i < hi_i:
                        mid = (lo_i + hi_i) >> 1
                        if grid[mid] <= q:
                            lo_i = mid + 1
                        else:
                            hi_i = mid
                    i = min(max(lo_i - 1, 0), s - 2)
                w = clip((q - grid[i]) / (grid[i + 1] - grid[i]), 0.0, 1.0)
                if nearest:
                    jn = j_next[i + 1, c] if w >= 0.5 else j_next[i, c]
                else:
                    jn = (1.0 - w) * j_next[i, c] + w * j_next[i + 1, c]
                bad = bad_st[a, c] or bad_p[b, c] or q <= soc_floor
                total = cost_st[a, c] + dcost[b, c] + big_g * (1.0 if bad else 0.0) + jn
                if total != total:
                    nan = True
                elif total < best:
                    best = total
            j_now[a, b] = np.nan if nan else best


def _nearest_index(grid, q):
    s = grid.size
    i = np.clip(np.searchsorted(grid, q, side="right") - 1, 0, s - 2)
    w = np.clip((q - grid[i]) / (grid[i + 1] - grid[i]), 0.0, 1.0)
    return np.where(w >= 0.5, i + 1, i)


# --------------------------------------------------------------------------- Volt


@dataclass(frozen=True)
class VoltControlSet:
    """The distinct controls (= previous-control classes) of the Volt DP."""

    mode: np.ndarray  # (C,) int
    level: np.ndarray  # (C,) power level index (0 for EV modes)
    power_w: np.ndarray  # (C,) engine power request (0 for EV modes)
    n_power_levels: int

    @classmethod
    def build(cls, p: VoltParams, n_power_levels: int) -> VoltControlSet:
        levels_w = np.linspace(0.0, p.drive_unit.engine_max_power_w, n_power_levels)
        mode = [EV1, EV2] + [m for m in VOLT_ER_MODES for _ in range(n_power_levels)]
        level = [0, 0] + [j for _ in VOLT_ER_MODES for j in range(n_power_levels)]
        mode = np.array(mode, dtype=np.int64)
        level = np.array(level, dtype=np.int64)
        return cls(mode, level, np.where(mode >= LER, levels_w[level], 0.0), n_power_levels)

    @property
    def size(self) -> int:
        return int(self.mode.size)

    @property
    def engine_on(self) -> np.ndarray:
        return self.mode >= LER

    def mode_power_actions(self, index) -> np.ndarray:
        """(N, 2) int64 ``"mode+power"`` env actions (mode, power level) of controls
        ``index`` (N,)."""
        return np.stack([self.mode[index], self.level[index]], axis=1).astype(np.int64)

    def index(self, mode: int, level: int) -> int:
        if mode < LER:
            return int(mode)
        return 2 + VOLT_ER_MODES.index(int(mode)) * self.n_power_levels + int(level)


class VoltStage(NamedTuple):
    """Stage arrays of one step (kept with ``keep_tables``): the stage of (SOC node s,
    previous class c', control c) is ``cost_st[s, c] + dcost[c', c] + BIG_G x
    (bad_st[s, c] | bad_pair[c', c])`` and its next SOC ``socn_st[s, c] + dsoc[c', c]``."""

    cost_st: np.ndarray  # (S, C)
    socn_st: np.ndarray  # (S, C)
    bad_st: np.ndarray  # (S, C)
    dcost: np.ndarray  # (C', C)
    dsoc: np.ndarray  # (C', C)
    bad_pair: np.ndarray  # (C', C)


class VoltFill(NamedTuple):
    """Per-step values of the state parts the backward pass does not track (N,)."""

    v1_v: np.ndarray
    v2_v: np.ndarray
    batt_temp_c: np.ndarray
    coolant_c: np.ndarray
    catalyst_c: np.ndarray
    time_since_switch_s: np.ndarray


@dataclass
class VoltDPResult:
    """Outcome of :func:`dp_volt_cs` (costs in g of fuel, SOC as a fraction)."""

    vehicle: str
    cycle: str
    cost_g: float  # DP value at the initial state (fuel + terminal cost), backward pass
    actions: np.ndarray  # (N, 2) int: mode, power level: the env's "mode+power" actions
    soc_path: np.ndarray  # (N + 1,) forward pass (true physics)
    fuel_g: float  # forward pass fuel, penalties included
    final_soc: float
    initial_soc: float
    target_soc: float
    soc_corrected_fuel_g: float  # SAE J1711 style, initial vs final SOC
    forward_cost_g: float  # forward pass stage costs + terminal cost (what the value predicts)
    mode: np.ndarray  # (N,)
    power_level: np.ndarray  # (N,)
    engine_power_w: np.ndarray  # (N,) requested
    fuel_path_g: np.ndarray  # (N,) per step
    penalties_g: dict  # forward pass totals per penalty
    engine_starts: int
    mode_switches: int
    soc_grid: np.ndarray
    n_power_levels: int
    terminal: str
    costate_g_per_soc: float | None  # lambda of the last pass's terminal ("costate")
    terminal_cost: TerminalCost  # the last pass's terminal cost, final SOC -> g
    touched_grid_top: bool
    infeasible_steps: int  # forward steps where every control was infeasible
    timings_s: dict = field(default_factory=dict)
    passes: list = field(default_factory=list)  # (value, forward cost) per pass
    cost_to_go: np.ndarray | None = None  # (N + 1, S, C) if keep_tables
    stages: list | None = None  # per step VoltStage if keep_tables
    switch_cost_g: float = 0.0  # the extra cost per mode switch it was solved with

    @property
    def replay_gap(self) -> float:
        """(forward cost - DP value) / DP value: the modelling error of the backward pass."""
        return (self.forward_cost_g - self.cost_g) / max(abs(self.cost_g), 1e-9)


def _volt_stage_cost(res, dt_s, unmet_g_per_j, soc_floor, switch_cost_g):
    """Stage of the Volt DP per physics result: (cost without the infeasibility
    charge (g), infeasible, next SOC)."""
    unmet_w = np.maximum(res.unmet_power_w, 0.0)
    # an ER control whose engine cannot run (FER outside the engine's running
    # window: it stalls) is not the engine-on control the DP's state says it is
    stalled = (np.asarray(res.mode) >= LER) & ~np.asarray(res.engine_on, dtype=bool)
    bad = (unmet_w > UNMET_TOL_W) | (res.soc <= soc_floor) | stalled
    cost = (res.fuel_g + unmet_g_per_j * unmet_w * dt_s
            + switch_cost_g * np.asarray(res.switched, dtype=float))
    return cost, bad, res.soc


def _unmet_g_per_j(p: VoltParams) -> float:
    return UNMET_FACTOR / (p.engine.fuel_lhv_j_per_kg * 1e-3 * ENGINE_TO_BATTERY_EFFICIENCY)


class _VoltStageModel:
    """Stage costs of the Volt DP (see the module doc, "Separable evaluation")."""

    def __init__(self, p: VoltParams, demands: CycleDemands, grid: np.ndarray,
                 ctrl: VoltControlSet, fill: VoltFill, soc_ref: float, switch_cost_g: float):
        self.p, self.d, self.grid, self.ctrl, self.fill = p, demands, grid, ctrl, fill
        self.soc_ref = float(soc_ref)
        self.switch_cost_g = float(switch_cost_g)
        self.unmet_g_per_j = _unmet_g_per_j(p)
        self.soc_floor = float(p.battery.soc_min) + 1e-9
        n, c = demands.n_steps, ctrl.size
        # requested engine points of every control at every step (N, C)
        w_ax = 0.5 * (demands.v0_mps + demands.v1_mps) / p.drive_unit.wheel_radius_m
        w_req, t_req = engine_request(p, np.broadcast_to(ctrl.mode, (n, c)), w_ax[:, None],
                                      np.broadcast_to(ctrl.power_w, (n, c)))
        # the point each control holds at each step (the request, unless a limit
        # reduces the torque): run from the request at the reference SOC
        self.w_hold = np.asarray(w_req, float) * ctrl.engine_on
        self.t_hold = np.asarray(t_req, float) * ctrl.engine_on
        held_w, held_t = np.empty((n, c)), np.empty((n, c))
        for ks in self._chunks(n, 4 * CHUNK_STEPS):
            _, _, _, nxt = self._steady(ks, np.full((ks.size, c), self.soc_ref))
            held_w[ks] = nxt.engine_speed_radps.reshape(ks.size, c)
            held_t[ks] = nxt.engine_torque_nm.reshape(ks.size, c)
        self.w_hold, self.t_hold = held_w, held_t
        # steady runs (holding that point) at the reference SOC: the baseline of the
        # pair differences and the operating point each class leaves behind
        self.ref_cost = np.empty((n, c))
        self.ref_socn = np.empty((n, c))
        self.w_end = np.empty((n, c))
        self.t_end = np.empty((n, c))
        for ks in self._chunks(n, 4 * CHUNK_STEPS):
            cost, _, socn, nxt = self._steady(ks, np.full((ks.size, c), self.soc_ref))
            self.ref_cost[ks] = cost
            self.ref_socn[ks] = socn
            self.w_end[ks] = nxt.engine_speed_radps.reshape(ks.size, c)
            self.t_end[ks] = nxt.engine_torque_nm.reshape(ks.size, c)

    @staticmethod
    def _chunks(n, size):
        return [np.arange(k0, min(n, k0 + size)) for k0 in range(0, n, size)]

    # -- physics evaluation

    def _state(self, ks, soc, mode, on, w_e, t_e) -> VoltState:
        """Previous states for steps ks (K,) x any trailing batch (soc etc. (K, B))."""
        f = self.fill
        shape = soc.shape

        def per_step(a):
            return np.broadcast_to(np.asarray(a)[ks][:, None], shape).reshape(-1)

        return VoltState(
            battery=BatteryState(soc=soc.reshape(-1), v1_v=per_step(f.v1_v),
                                 v2_v=per_step(f.v2_v), temp_c=per_step(f.batt_temp_c)),
            mode=np.broadcast_to(mode, shape).reshape(-1).astype(np.int64),
            engine_on=np.broadcast_to(on, shape).reshape(-1).astype(bool),
            engine_speed_radps=np.broadcast_to(w_e, shape).reshape(-1).astype(float),
            engine_torque_nm=np.broadcast_to(t_e, shape).reshape(-1).astype(float),
            coolant_c=per_step(f.coolant_c), catalyst_c=per_step(f.catalyst_c),
            time_since_switch_s=per_step(f.time_since_switch_s))

    def stage_cost(self, res):
        """(cost without the infeasibility charge (g), infeasible, next SOC), flat."""
        return _volt_stage_cost(res, self.d.dt_s, self.unmet_g_per_j, self.soc_floor,
                                self.switch_cost_g)

    def _steady(self, ks, soc):
        """Every control from its own class's steady state at SOC ``soc`` (K, B) where
        B is a multiple of C (controls vary fastest)."""
        c = self.ctrl.size
        k_n, b = soc.shape
        reps = b // c
        ci = np.tile(np.arange(c), reps)  # (B,)
        mode, on = self.ctrl.mode[ci], self.ctrl.engine_on[ci]
        w0, t0 = self.w_hold[ks][:, ci], self.t_hold[ks][:, ci]  # (K, B)
        state = self._state(ks, soc, mode[None, :], on[None, :], w0, t0)
        controls = VoltControls(mode=np.broadcast_to(mode, (k_n, b)).reshape(-1),
                                engine_power_w=np.broadcast_to(self.ctrl.power_w[ci],
                                                               (k_n, b)).reshape(-1),
                                regen_fraction=np.ones(k_n * b))
        res, nxt = volt_step(self.p, state, self.d.at(ks, b), controls,
                             limit_surplus=False)
        cost, bad, socn = self.stage_cost(res)
        return cost.reshape(k_n, b), bad.reshape(k_n, b), socn.reshape(k_n, b), nxt

    def chunk(self, ks):
        """Stage arrays for steps ``ks``: cost, infeasible, next SOC of the steady runs
        (K, S, C); differences of cost and next SOC, infeasible of the pairs (K, C, C)."""
        c, s = self.ctrl.size, self.grid.size
        k_n = ks.size
        soc = np.broadcast_to(np.repeat(self.grid, c)[None, :], (k_n, s * c))
        cost_st, bad_st, socn_st, _ = self._steady(ks, soc)
        cost_st = cost_st.reshape(k_n, s, c)
        bad_st = bad_st.reshape(k_n, s, c)
        socn_st = socn_st.reshape(k_n, s, c)
        # pairs (previous class, control) at the reference SOC
        prev = np.repeat(np.arange(c), c)  # previous class, slow
        cur = np.tile(np.arange(c), c)  # control, fast
        k_prev = np.maximum(ks - 1, 0)
        w_prev = np.where((ks > 0)[:, None], self.w_end[k_prev][:, prev],
                          self.w_hold[ks][:, prev])
        t_prev = np.where((ks > 0)[:, None], self.t_end[k_prev][:, prev],
                          self.t_hold[ks][:, prev])
        soc_p = np.full((k_n, c * c), self.soc_ref)
        state = self._state(ks, soc_p, self.ctrl.mode[prev][None, :],
                            self.ctrl.engine_on[prev][None, :], w_prev, t_prev)
        controls = VoltControls(
            mode=np.broadcast_to(self.ctrl.mode[cur], (k_n, c * c)).reshape(-1),
            engine_power_w=np.broadcast_to(self.ctrl.power_w[cur], (k_n, c * c)).reshape(-1),
            regen_fraction=np.ones(k_n * c * c))
        res, _ = volt_step(self.p, state, self.d.at(ks, c * c), controls,
                           limit_surplus=False)
        cost_p, bad_p, socn_p = self.stage_cost(res)
        dcost = cost_p.reshape(k_n, c, c) - self.ref_cost[ks][:, None, :]
        dsoc = socn_p.reshape(k_n, c, c) - self.ref_socn[ks][:, None, :]
        return cost_st, bad_st, socn_st, dcost, dsoc, bad_p.reshape(k_n, c, c)


TERMINALS = ("costate", "constraint", "soc-corrected")
COSTATE_BAND = 0.25  # "costate" terminal: slopes lambda x (1 +/- band) either side of the target


def _j1711_g_per_soc(p: VoltParams) -> float:
    """Fuel (g) the SAE J1711-style correction charges per unit of SOC."""
    return float(soc_fuel_equivalent_g(1.0, p.battery.nominal_energy_wh,
                                       p.engine.fuel_lhv_j_per_kg))


@dataclass(frozen=True)
class TerminalCost:
    """Terminal cost (g) of a final SOC: ``below`` g per unit SOC under ``target``,
    minus ``above`` g per unit SOC over it (a credit)."""

    target: float
    below: float
    above: float

    def __call__(self, soc):
        s = np.asarray(soc, dtype=float)
        return (self.below * np.maximum(self.target - s, 0.0)
                - self.above * np.maximum(s - self.target, 0.0))


def _volt_terminal(p: VoltParams, target: float, terminal: str,
                   factor: float = TERMINAL_CONSTRAINT_FACTOR,
                   costate: float | None = None) -> TerminalCost:
    """The terminal cost as a function of final SOC (g).

    ``constraint``: ``factor`` x the J1711 fuel equivalent of the deficit below the
    target, no credit above; ``soc-corrected``: the J1711 equivalent both ways;
    ``costate`` with ``costate`` (g per unit SOC, from a previous pass): slopes
    ``costate x (1 + COSTATE_BAND)`` below and ``costate x (1 - COSTATE_BAND)`` above
    the target (without it: as ``constraint``).
    """
    per_soc = _j1711_g_per_soc(p)
    if terminal not in TERMINALS:
        raise ValueError(f"terminal must be one of {list(TERMINALS)}, got {terminal!r}")
    if terminal == "soc-corrected":
        return TerminalCost(target, per_soc, per_soc)
    if terminal == "costate" and costate is not None:
        return TerminalCost(target, costate * (1.0 + COSTATE_BAND),
                            costate * (1.0 - COSTATE_BAND))
    return TerminalCost(target, factor * per_soc, 0.0)


def _costate(grid, j0, soc0, per_soc) -> float | None:
    """-dJ0/dSOC at the initial SOC (central difference over the neighbouring nodes),
    if it is a plausible marginal value of SOC (0.2..5 x the J1711 rate)."""
    i = int(np.argmin(np.abs(grid - soc0)))
    lo, hi = max(i - 1, 0), min(i + 1, grid.size - 1)
    if hi == lo:
        return None
    lam = -(j0[hi] - j0[lo]) / (grid[hi] - grid[lo])
    if not (np.isfinite(lam) and 0.2 * per_soc <= lam <= 5.0 * per_soc):
        return None
    return float(lam)


def default_grid_problem(p: VoltParams, soc0: float, target: float | None = None,
                         n_soc: int = 61) -> str | None:
    """Why the default SOC grid cannot serve a start at ``soc0`` (None if it can):
    stretched beyond ``DEFAULT_GRID_WIDEN_LIMIT`` x its charge-sustaining width."""
    target = float(p.charge_sustaining.target_soc if target is None else target)
    lo = float(p.battery.soc_min)
    hi_cs = target + 0.04
    hi = max(hi_cs, soc0 + 0.02)
    if hi - lo <= DEFAULT_GRID_WIDEN_LIMIT * (hi_cs - lo):
        return None
    return (f"initial SOC {soc0:.3g} is far above the charge-sustaining target "
            f"{target:.3g}: the default SOC grid would stretch to {hi:.3g}, "
            f"{(hi - lo) / (int(n_soc) - 1):.2g} SOC between its {int(n_soc)} nodes "
            f"against {(hi_cs - lo) / (int(n_soc) - 1):.2g} from the target, too coarse "
            "for an optimum (a charge-depleting start: the Volt DP is charge "
            "sustaining). Start near the target, or pass soc_grid= with the spacing "
            f"you need (e.g. np.linspace(0.15, 0.92, 800): ~{800 / int(n_soc):.0f}x the "
            f"time of {int(n_soc)} nodes)")


def _soc_grid(p: VoltParams, soc_grid, n_soc, target, soc0):
    if soc_grid is None:
        problem = default_grid_problem(p, soc0, target, n_soc)
        if problem is not None:
            raise ValueError(problem)
        grid = np.linspace(float(p.battery.soc_min), max(target + 0.04, soc0 + 0.02),
                           int(n_soc))
    else:
        grid = np.asarray(soc_grid, dtype=float).reshape(-1)
    grid = np.unique(np.concatenate([grid, [target, soc0]]))
    if grid.size < 3:
        raise ValueError(f"the SOC grid needs at least 3 nodes, got {grid.size}")
    return grid


def _volt_fill_warm(p: VoltParams, n: int, batt_temp_c: float, warm: bool,
                    ambient_c: float) -> VoltFill:
    st = (warm_state(p, 1, soc=0.5, temp_c=batt_temp_c) if warm else
          volt_initial_state(p, 1, soc=0.5, temp_c=ambient_c))
    z = np.zeros(n)
    return VoltFill(z, z.copy(), np.full(n, batt_temp_c), np.full(n, st.coolant_c[0]),
                    np.full(n, st.catalyst_c[0]), np.full(n, 1e3))


def _price_controls(p: VoltParams, ctrl: VoltControlSet, state: VoltState,
                    demand: StepDemand, j_next: np.ndarray, grid: np.ndarray,
                    unmet_g_per_j: float, soc_floor: float, switch_cost_g: float):
    """Every control from each of B states through the true physics, priced as the
    forward pass does: stage cost + BIG_G if infeasible + the cost-to-go ``j_next``
    ((B, S, C): each state's table of the next step) interpolated at the SOC the
    control leads to. Returns (physics result and next state, flat B x C with the
    controls fastest; its stage cost and infeasible flags, flat; total cost (B, C))."""
    c = ctrl.size
    b = np.asarray(state.battery.soc).reshape(-1).size
    d = map_rows(demand, lambda a: np.repeat(np.broadcast_to(a.astype(float), (b,)), c))
    controls = VoltControls(mode=np.tile(ctrl.mode, b), engine_power_w=np.tile(ctrl.power_w, b),
                            regen_fraction=np.ones(b * c))
    res, nxt = volt_step(p, repeat_rows(state, c), d, controls, limit_surplus=False)
    cost, bad, socn = _volt_stage_cost(res, demand.dt_s, unmet_g_per_j, soc_floor,
                                       switch_cost_g)
    q = socn.reshape(b, c)
    i = np.clip(np.searchsorted(grid, q, side="right") - 1, 0, grid.size - 2)
    w = np.clip((q - grid[i]) / (grid[i + 1] - grid[i]), 0.0, 1.0)
    rows, cols = np.arange(b)[:, None], np.arange(c)[None, :]
    jn = (1.0 - w) * j_next[rows, i, cols] + w * j_next[rows, i + 1, cols]
    return res, nxt, cost, bad, (cost + BIG_G * bad).reshape(b, c) + jn


def _volt_backward(model: _VoltStageModel, j_end: np.ndarray, nearest: bool,
                   keep_tables: bool):
    d, grid, c = model.d, model.grid, model.ctrl.size
    n = d.n_steps
    s = grid.size
    j_next = j_end.copy()
    tables = np.empty((n + 1, s, c))
    tables[n] = j_next
    stages = [None] * n if keep_tables else None
    for k1 in range(n, 0, -CHUNK_STEPS):
        ks = np.arange(max(0, k1 - CHUNK_STEPS), k1)
        cost_st, bad_st, socn_st, dcost, dsoc, bad_p = model.chunk(ks)
        for i in range(ks.size - 1, -1, -1):
            k = int(ks[i])
            # in numpy form (compiled as _volt_stage_min_k), with (S, C', C) arrays:
            #   socn = socn_st[i][:, None, :] + dsoc[i][None, :, :]
            #   jn = _interp_columns(grid, j_next, socn, cols, nearest=nearest)
            #   bad = bad_st[i][:, None, :] | bad_p[i][None, :, :] | (socn <= floor)
            #   j_now = (cost_st[i][:, None, :] + dcost[i][None, :, :] + BIG_G * bad
            #            + jn).min(axis=2)
            # (the pair's SOC change can take a steady next SOC under the floor: a
            # switch's clutch-sync energy, drawn where the battery has none left)
            j_now = np.empty((s, dsoc[i].shape[0]))
            run_rows(_volt_stage_min_k, s, grid, np.ascontiguousarray(j_next), socn_st[i],
                     dsoc[i], cost_st[i], dcost[i], bad_st[i], bad_p[i],
                     float(model.soc_floor), BIG_G, bool(nearest), j_now,
                     min_rows=STAGE_ROWS_PER_THREAD)
            tables[k] = j_now
            if keep_tables:
                stages[k] = VoltStage(cost_st[i], socn_st[i],
                                      bad_st[i], dcost[i], dsoc[i], bad_p[i])
            j_next = j_now
    return tables, stages


def _volt_forward(model: _VoltStageModel, tables, state0: VoltState):
    """Greedy pass through the exact physics with the DP's cost-to-go."""
    p, d, ctrl, grid = model.p, model.d, model.ctrl, model.grid
    n = d.n_steps
    state = state0
    choice = np.empty(n, dtype=np.int64)
    fuel = np.empty(n)
    stage = np.empty(n)
    soc = np.empty(n + 1)
    soc[0] = float(state.battery.soc[0])
    pens = {"catalyst": 0.0, "cold_start": 0.0, "cranking": 0.0, "transient": 0.0}
    starts = switches = infeasible = 0
    traj = {k: np.empty(n) for k in VoltFill._fields}
    for k in range(n):
        traj["v1_v"][k] = state.battery.v1_v[0]
        traj["v2_v"][k] = state.battery.v2_v[0]
        traj["batt_temp_c"][k] = state.battery.temp_c[0]
        traj["coolant_c"][k] = state.coolant_c[0]
        traj["catalyst_c"][k] = state.catalyst_c[0]
        traj["time_since_switch_s"][k] = state.time_since_switch_s[0]
        res, nxt, cost, bad, total = _price_controls(
            p, ctrl, state, d.at([k], 1), tables[k + 1][None], grid, model.unmet_g_per_j,
            model.soc_floor, model.switch_cost_g)
        best = int(np.argmin(total[0]))
        if bad[best]:
            infeasible += 1
        choice[k] = best
        fuel[k] = res.fuel_g[best]
        stage[k] = cost[best] + BIG_G * bad[best]
        pens["catalyst"] += float(res.pen_catalyst_g[best])
        pens["cold_start"] += float(res.pen_cold_start_g[best])
        pens["cranking"] += float(res.pen_cranking_g[best])
        pens["transient"] += float(res.pen_transient_g[best])
        starts += int(res.engine_started[best])
        switches += int(res.switched[best])
        state = take_rows(nxt, slice(best, best + 1))
        soc[k + 1] = float(state.battery.soc[0])
    fill = VoltFill(*(traj[f] for f in VoltFill._fields))
    return choice, fuel, stage, soc, pens, starts, switches, infeasible, fill


def dp_volt_cs(params: VoltParams, cycle, *, soc_grid=None, n_soc: int = 61,
               n_power_levels: int = 11, warm: bool = True, soc_target: float | None = None,
               init_soc: float | None = None, terminal: str = "costate",
               ambient_c: float | None = 22.0, batt_temp_c: float | None = None,
               initial_state: VoltState | None = None, switch_cost_g: float = 0.0,
               passes: int = 2, interpolation: str = "linear",
               terminal_factor: float = TERMINAL_CONSTRAINT_FACTOR,
               keep_tables: bool = False) -> VoltDPResult:
    """Charge-sustaining fuel optimum of the Volt on ``cycle`` by dynamic programming.

    Parameters
    ----------
    params: the Volt (``load_vehicle("volt")``).
    cycle: a :class:`~evgym.cycles.DriveCycle`, a bundled cycle name, or
        :class:`CycleDemands` (what :class:`DPAgent` passes: the env's own demands).
    soc_grid: SOC nodes; default ``n_soc`` nodes evenly over [soc_min, target +
        0.04] (and up to init_soc + 0.02; an init_soc that stretches it beyond twice
        that width raises ValueError). The target and the initial SOC are always
        added as nodes.
    n_power_levels: engine power levels ``j / (L - 1) x 75 kW`` (the env's).
    warm: warm engine (coolant at the thermostat, catalyst lit) for the initial
        state and the backward pass's thermal fill; False: a cold start (the
        forward pass is then exact, the backward value ignores the warm-up).
    soc_target: final SOC constraint (default ``params.charge_sustaining.target_soc``).
    init_soc: initial SOC (default the target).
    terminal: ``"constraint"`` (final SOC >= target, steep soft penalty below) or
        ``"soc-corrected"`` (J1711 fuel equivalent of the SOC difference, both ways).
    ambient_c: degC (22, the Volt env's default; None: the cycle's column, else 20).
    batt_temp_c: initial battery temperature (default the first step's ambient).
    initial_state: the exact initial state (overrides init_soc, warm, batt_temp_c
        for the forward pass; what the DP agent passes).
    switch_cost_g: extra cost per mode switch (0: pure fuel).
    passes: backward passes; pass n > 1 fills RC voltages, temperatures and the
        switch timer from pass n - 1's forward trajectory.
    interpolation: ``"linear"`` (default) or ``"nearest"`` (SOC snapped to the
        nearest node: the exact optimum of the quantised system, for tests).
    keep_tables: keep the cost-to-go (N + 1, S, C) and the per-step stage arrays.
    """
    t_start = time.perf_counter()
    if not isinstance(params, VoltParams):
        raise TypeError(f"dp_volt_cs needs VoltParams, got {type(params).__name__}")
    if interpolation not in ("linear", "nearest"):
        raise ValueError(f"interpolation must be 'linear' or 'nearest', got {interpolation!r}")
    if int(passes) < 1:
        raise ValueError(f"passes must be >= 1, got {passes!r}")
    p = params
    d = _as_demands(cycle, ambient_c, 20.0)
    n = d.n_steps
    target = float(p.charge_sustaining.target_soc if soc_target is None else soc_target)
    if initial_state is not None:
        state0 = initial_state
        soc0 = float(state0.battery.soc[0])
        t_batt = float(state0.battery.temp_c[0])
    else:
        soc0 = target if init_soc is None else float(init_soc)
        t_batt = float(d.ambient_c[0] if batt_temp_c is None else batt_temp_c)
        state0 = (warm_state(p, 1, soc=soc0, temp_c=t_batt) if warm else
                  volt_initial_state(p, 1, soc=soc0, temp_c=t_batt))
    grid = _soc_grid(p, soc_grid, n_soc, target, soc0)
    ctrl = VoltControlSet.build(p, int(n_power_levels))
    terminal_fn = _volt_terminal(p, target, terminal, terminal_factor)
    fill = _volt_fill_warm(p, n, t_batt, warm, float(d.ambient_c[0]))
    class0 = ctrl.index(int(state0.mode[0]), 0)
    if bool(state0.engine_on[0]):
        raise ValueError("the DP starts from an engine-off state (the env's episodes do)")
    timings: dict = {}
    log = []
    out = None
    costate = None
    tables = None
    for it in range(int(passes)):
        t0 = time.perf_counter()
        if tables is not None and terminal == "costate":
            lam = _costate(grid, tables[0][:, class0], soc0, _j1711_g_per_soc(p))
            if lam is not None:
                costate = lam
                terminal_fn = _volt_terminal(p, target, terminal, terminal_factor, lam)
        j_end = np.repeat(terminal_fn(grid)[:, None], ctrl.size, axis=1)
        model = _VoltStageModel(p, d, grid, ctrl, fill, soc_ref=target,
                                switch_cost_g=switch_cost_g)
        tables, stages = _volt_backward(model, j_end, interpolation == "nearest",
                                        keep_tables)
        t1 = time.perf_counter()
        value = float(_interp_columns(grid, tables[0], np.array([soc0]),
                                      np.array([class0]),
                                      nearest=interpolation == "nearest")[0])
        choice, fuel, stage, soc, pens, starts, switches, infeasible, traj = _volt_forward(
            model, tables, state0)
        t2 = time.perf_counter()
        timings[f"backward_{it + 1}"] = t1 - t0
        timings[f"forward_{it + 1}"] = t2 - t1
        fwd = float(stage.sum()) + float(terminal_fn(soc[-1]))
        log.append({"value_g": value, "forward_cost_g": fwd, "costate_g_per_soc": costate,
                    "final_soc": float(soc[-1])})
        out = (value, choice, fuel, soc, pens, starts, switches, infeasible, fwd, tables,
               stages)
        fill = traj
    value, choice, fuel, soc, pens, starts, switches, infeasible, fwd, tables, stages = out
    timings["total"] = time.perf_counter() - t_start
    modes, levels = ctrl.mode[choice], ctrl.level[choice]
    lhv = p.engine.fuel_lhv_j_per_kg
    return VoltDPResult(
        vehicle=p.name, cycle=d.name, cost_g=value,
        actions=np.stack([modes, levels], axis=1).astype(np.int64), soc_path=soc,
        fuel_g=float(fuel.sum()), final_soc=float(soc[-1]), initial_soc=soc0,
        target_soc=target,
        soc_corrected_fuel_g=float(soc_corrected_fuel_g(fuel.sum(), soc0, soc[-1],
                                                        p.battery.nominal_energy_wh, lhv)),
        forward_cost_g=fwd, mode=modes, power_level=levels,
        engine_power_w=ctrl.power_w[choice], fuel_path_g=fuel, penalties_g=pens,
        engine_starts=starts, mode_switches=switches, soc_grid=grid,
        n_power_levels=ctrl.n_power_levels, terminal=terminal, costate_g_per_soc=costate,
        terminal_cost=terminal_fn,
        touched_grid_top=bool(soc.max() >= grid[-1] - 1e-12), infeasible_steps=infeasible,
        timings_s=timings, passes=log, cost_to_go=tables if keep_tables else None,
        stages=stages, switch_cost_g=float(switch_cost_g))


class VoltDPPolicy:
    """The Volt DP's decision rule, from any state at any step of its cycle.

    At step ``k`` it picks the control that minimises the stage cost (true physics
    from the given state, as the forward pass does) plus the backward pass's
    cost-to-go at step ``k + 1``, interpolated at the SOC the control leads to.
    Along the DP's own trajectory this is its plan; off it (another SOC, mode or
    engine point), it is the DP's answer there: an expert to label states with
    (imitation learning, DAgger) or to study the optimum's feedback law.

    ``result`` must come from :func:`dp_volt_cs` with ``keep_tables=True``, and the
    states and demands must be those of its cycle (step ``k`` of ``result``).
    """

    def __init__(self, params: VoltParams, result: VoltDPResult):
        if result.cost_to_go is None:
            raise ValueError("VoltDPPolicy needs the cost-to-go: solve with "
                             "dp_volt_cs(..., keep_tables=True)")
        if result.vehicle != params.name:
            raise ValueError(f"the DP result is for {result.vehicle!r}, the params are "
                             f"{params.name!r}")
        self.params = params
        self.result = result
        self.ctrl = VoltControlSet.build(params, result.n_power_levels)
        self.n_steps = int(result.cost_to_go.shape[0] - 1)
        self._unmet_g_per_j = _unmet_g_per_j(params)
        self._soc_floor = float(params.battery.soc_min) + 1e-9

    def control_costs(self, state: VoltState, demand: StepDemand, k) -> np.ndarray:
        """(B, C) cost (g) of each control for each of the B states at steps ``k``:
        stage + cost-to-go, infeasible controls charged ``BIG_G``."""
        b = np.asarray(state.battery.soc).reshape(-1).size
        k = np.broadcast_to(np.asarray(k, dtype=np.int64), (b,))
        if np.any((k < 0) | (k >= self.n_steps)):
            raise ValueError(f"step k must lie in [0, {self.n_steps}), got "
                             f"{k.min()}..{k.max()}")
        *_, total = _price_controls(self.params, self.ctrl, state, demand,
                                    self.result.cost_to_go[k + 1], self.result.soc_grid,
                                    self._unmet_g_per_j, self._soc_floor,
                                    self.result.switch_cost_g)
        return total

    def __call__(self, state: VoltState, demand: StepDemand, k) -> np.ndarray:
        """(B, 2) int64 actions of the env's ``"mode+power"`` action mode."""
        best = np.argmin(self.control_costs(state, demand, k), axis=1)
        return self.ctrl.mode_power_actions(best)


# --------------------------------------------------------------------------- BEV


@dataclass
class BEVDPResult:
    """Outcome of :func:`dp_bev` (costs in J: battery energy + env penalties)."""

    vehicle: str
    cycle: str
    cost_j: float  # DP value at the initial state (backward pass)
    actions: np.ndarray  # (N, 2): gear, regen level index
    gear: np.ndarray  # (N,) requested gear
    regen_fraction: np.ndarray  # (N,)
    regen_levels: np.ndarray
    energy_j: float  # forward pass battery terminal energy
    forward_cost_j: float  # forward pass energy + shift and unmet penalties
    shifts: int
    unmet_j: float
    soc_path: np.ndarray
    timings_s: dict = field(default_factory=dict)
    passes: list = field(default_factory=list)

    @property
    def replay_gap(self) -> float:
        return (self.forward_cost_j - self.cost_j) / max(abs(self.cost_j), 1e-9)


def dp_bev(params: BEVParams, cycle, *, regen_levels=(0.0, 0.25, 0.5, 0.75, 1.0),
           init_soc: float = 0.9, ambient_c: float | None = None,
           batt_temp_c: float | None = None, initial_state: BEVState | None = None,
           shift_penalty_j: float = 1.0e3, unmet_penalty: float = 10.0,
           passes: int = 2) -> BEVDPResult:
    """Least battery energy (+ shift / unmet penalties, J) of a BEV on ``cycle``.

    State: gear. Controls: gear x ``regen_levels``. ``shift_penalty_j`` and
    ``unmet_penalty`` default to the env's (0.1 reward unit = 1 kJ per shift; 10 x
    unmet energy), so the cost is minus the env's return x 1e4 J. The battery
    state of the backward pass is a nominal trajectory (see the module doc);
    ``initial_state`` (the env's, for the DP agent) overrides init_soc/batt_temp_c
    and the initial gear (default: the lowest gear feasible at the start speed, as
    the env). ``ambient_c`` None: the cycle's column, else 20 degC (the BEV envs').
    """
    t_start = time.perf_counter()
    if not isinstance(params, BEVParams):
        raise TypeError(f"dp_bev needs BEVParams, got {type(params).__name__}")
    p = params
    d = _as_demands(cycle, ambient_c, 20.0)
    n, g = d.n_steps, p.n_gears
    levels = np.asarray(regen_levels, dtype=float).reshape(-1)
    if levels.size == 0 or np.any(~np.isfinite(levels) | (levels < 0) | (levels > 1)):
        raise ValueError(f"regen_levels must be fractions in [0, 1], got {regen_levels!r}")
    # highest fraction first: where the fraction does not matter (no braking) the
    # tie goes to full regeneration
    levels = np.unique(levels)[::-1].copy()
    r = levels.size
    if initial_state is None:
        t_batt = float(d.ambient_c[0] if batt_temp_c is None else batt_temp_c)
        gear0, _ = feasible_gear(p, np.zeros(1, dtype=np.int64), np.array([d.v0_mps[0]]))
        initial_state = bev_initial_state(p, 1, soc=init_soc, temp_c=t_batt, gear=gear0)
    state0 = initial_state
    c = g * r
    c_gear = np.repeat(np.arange(g), r)  # controls: gear slow, regen fast
    c_frac = np.tile(levels, g)
    dt = d.dt_s
    batt_fill = BatteryState(*(np.full(n, float(np.asarray(a)[0])) for a in state0.battery))
    batt_fill = batt_fill._replace(v1_v=np.zeros(n), v2_v=np.zeros(n))
    timings: dict = {}
    log = []
    out = None

    def stage(res):  # the env's reward terms x -1e4 (J)
        unmet = np.maximum(res.unmet_power_w, 0.0) * dt
        return (res.batt_power_w * dt + shift_penalty_j * res.shifted
                + unmet_penalty * unmet), unmet

    for it in range(int(passes)):
        t0 = time.perf_counter()
        # all steps x previous gear x control in chunked batched calls
        b = g * c
        prev = np.repeat(np.arange(g), c)
        cur = np.tile(np.arange(c), g)
        stage_cost = np.empty((n, g, c))
        next_gear = np.empty((n, g, c), dtype=np.int64)
        for k0 in range(0, n, 8 * CHUNK_STEPS):
            ks = np.arange(k0, min(n, k0 + 8 * CHUNK_STEPS))

            def per_step(a, ks=ks, b=b):
                return np.repeat(np.asarray(a)[ks], b)

            st = BEVState(BatteryState(*(per_step(a) for a in batt_fill)),
                          np.tile(prev, ks.size), np.full(ks.size * b, 1e3))
            ctl = BEVControls(np.tile(c_gear[cur], ks.size), np.tile(c_frac[cur], ks.size))
            res, _ = bev_step(p, st, d.at(ks, b), ctl)
            cost, _ = stage(res)
            stage_cost[ks] = cost.reshape(ks.size, g, c)
            next_gear[ks] = np.asarray(res.gear).reshape(ks.size, g, c)
        tables = np.zeros((n + 1, g))
        for k in range(n - 1, -1, -1):
            tables[k] = (stage_cost[k] + tables[k + 1][next_gear[k]]).min(axis=1)
        t1 = time.perf_counter()
        value = float(tables[0][int(state0.gear[0])])
        # forward pass, exact physics
        state = state0
        choice = np.empty(n, dtype=np.int64)
        energy = penalty = unmet_total = 0.0
        shifts = 0
        soc = np.empty(n + 1)
        soc[0] = float(state.battery.soc[0])
        traj = {f: np.empty(n) for f in BatteryState._fields}
        ctl = BEVControls(c_gear.copy(), c_frac.copy())
        for k in range(n):
            for f in BatteryState._fields:
                traj[f][k] = float(getattr(state.battery, f)[0])
            tiled = repeat_rows(state, c)
            res, nxt = bev_step(p, tiled, d.at([k], c), ctl)
            cost, unmet = stage(res)
            total = cost + tables[k + 1][np.asarray(res.gear)]
            best = int(np.argmin(total))
            choice[k] = best
            energy += float(res.batt_power_w[best] * dt)
            penalty += float(cost[best] - res.batt_power_w[best] * dt)
            unmet_total += float(unmet[best])
            shifts += int(res.shifted[best])
            state = take_rows(nxt, slice(best, best + 1))
            soc[k + 1] = float(state.battery.soc[0])
        t2 = time.perf_counter()
        timings[f"backward_{it + 1}"] = t1 - t0
        timings[f"forward_{it + 1}"] = t2 - t1
        fwd = energy + penalty
        log.append({"value_j": value, "forward_cost_j": fwd})
        out = (value, choice, energy, fwd, shifts, unmet_total, soc)
        batt_fill = BatteryState(*(traj[f] for f in BatteryState._fields))
    value, choice, energy, fwd, shifts, unmet_total, soc = out
    timings["total"] = time.perf_counter() - t_start
    return BEVDPResult(
        vehicle=p.name, cycle=d.name, cost_j=value,
        actions=np.stack([c_gear[choice], choice % r], axis=1).astype(np.int64),
        gear=c_gear[choice], regen_fraction=c_frac[choice], regen_levels=levels,
        energy_j=energy, forward_cost_j=fwd, shifts=shifts, unmet_j=unmet_total,
        soc_path=soc, timings_s=timings, passes=log)


dp_bolt2 = dp_bev  # the two-speed Bolt is the BEV the gear DP is for


# --------------------------------------------------------------------------- agent

_CACHE: dict = {}
_CACHE_SIZE = 32


def _params_key(params):
    try:
        hash(params)
        return params
    except TypeError:  # unhashable parameters: identity
        return ("id", id(params))


def _state_key(state) -> str:
    h = hashlib.sha1()
    leaves = list(state.battery) + list(state[1:])
    for a in leaves:
        h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
    return h.hexdigest()


def _cached(key, compute):
    if key in _CACHE:
        return _CACHE[key]
    value = compute()
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = value
    return value


def clear_cache() -> None:
    """Forget every cached DP solution."""
    _CACHE.clear()


class DPAgent(Agent):
    """Replays the DP optimum of the episode the env runs.

    On the first ``act`` of an episode it reads the episode's demands (cycle, or
    segment, and ambient) and the exact initial state from the env's core,
    solves (:func:`dp_volt_cs` / :func:`dp_bev`; solutions are cached by vehicle,
    demands, initial state and settings) and then returns the planned action of
    each step. Extra keyword arguments go to the DP function (e.g.
    ``n_soc=15``) over the settings of ``preset`` (:func:`dp_settings`; default
    ``"fine"``, the reference optimum; ``None``: the DP function's own defaults).

    Action modes: Volt ``"mode+power"`` (exact) or ``"continuous"`` (the level's
    power in float32); Bolt2Speed ``"gear"`` (full regen only) or ``"gear+regen"``
    (gear x regen levels); a single-speed BEV ``"regen"``.
    """

    name = "dp"
    action_mode = None  # adapts: see PREFERRED_ACTION_MODES (volt: mode+power)
    vehicles = ("bev", "volt")
    DEFAULT_PRESET = "fine"

    def __init__(self, env, preset: str | None = DEFAULT_PRESET, **kwargs):
        super().__init__(env, preset=preset, **kwargs)
        core = self.core
        self.kind = "volt" if isinstance(core.params, VoltParams) else "bev"
        dp_kwargs = dp_settings(preset, self.kind) if preset is not None else {}
        dp_kwargs.update(kwargs)
        self.dp_kwargs = dp_kwargs
        am = core.action_mode
        if self.kind == "volt" and am not in ("mode+power", "continuous"):
            raise ValueError(f"the dp agent needs the Volt env's action_mode 'mode+power' "
                             f"(or 'continuous'), got {am!r}: in 'mode' the engine power "
                             "is the built-in supervisor's")
        if self.kind == "bev":
            if am == "regen" and core.params.n_gears > 1:
                raise ValueError("the dp agent needs action_mode 'gear' or 'gear+regen' on a "
                                 "multi-speed BEV (in 'regen' the env's rule picks the gear)")
        self.plan = None
        self._plan_key = None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._plan_key = None

    def _solve(self):
        core = self.core
        d = CycleDemands.from_core(core, 0)
        state = map_rows(core.state, lambda a: a[:1].copy())
        kw = dict(self.dp_kwargs)
        if self.kind == "volt":
            kw.setdefault("n_power_levels", core.n_power_levels)
            if kw["n_power_levels"] != core.n_power_levels:
                raise ValueError(f"n_power_levels {kw['n_power_levels']} differs from the "
                                 f"env's {core.n_power_levels}")
            kw.setdefault("warm", not core.cold_start)
            kw.setdefault("soc_target", core.target_soc)
            key = ("volt", _params_key(core.params), d.digest(), _state_key(state),
                   tuple(sorted((k, repr(v)) for k, v in kw.items())))
            return key, lambda: dp_volt_cs(core.params, d, initial_state=state, **kw)
        if core.action_mode == "gear":
            kw["regen_levels"] = (1.0,)
        elif core.action_mode == "regen":
            kw.setdefault("regen_levels", (0.0, 0.25, 0.5, 0.75, 1.0))
        kw.setdefault("shift_penalty_j", core.shift_penalty * 1.0e4)
        kw.setdefault("unmet_penalty", core.unmet_penalty)
        key = ("bev", _params_key(core.params), d.digest(), _state_key(state),
               tuple(sorted((k, repr(v)) for k, v in kw.items())))
        return key, lambda: dp_bev(core.params, d, initial_state=state, **kw)

    def act(self, obs, info):
        core = self.core
        k = int(core.episode_step[0])
        if k == 0 or self.plan is None:
            key, compute = self._solve()
            if key != self._plan_key:
                self.plan = _cached(key, compute)
                self._plan_key = key
            self._offset = k
        i = k - self._offset
        a = self.plan.actions[min(i, len(self.plan.actions) - 1)]
        if self.kind == "volt":
            mode, level = int(a[0]), int(a[1])
            if core.action_mode == "mode+power":
                return np.array([mode, level], dtype=np.int64)
            from evgym.vehicles.volt import N_MODES

            a0 = -1.0 + (mode + 0.5) * 2.0 / N_MODES
            a1 = 2.0 * level / (core.n_power_levels - 1) - 1.0
            return np.array([a0, a1], dtype=np.float32)
        gear, frac = int(a[0]), float(self.plan.regen_levels[int(a[1])])
        if core.action_mode == "gear":
            return gear
        if core.action_mode == "regen":
            return np.array([frac], dtype=np.float32)
        g = core.params.n_gears
        return np.array([-1.0 + (gear + 0.5) * 2.0 / g, 2.0 * frac - 1.0], dtype=np.float32)


def _dp_factory(env, arg: str | None = None, **kwargs) -> DPAgent:
    """``dp`` or ``dp:PRESET`` (coarse, medium, fine; case and spaces ignored)."""
    if arg is not None:
        preset = arg.strip().lower()
        if "preset" in kwargs and kwargs["preset"] != preset:
            raise ValueError(f"agent spec 'dp:{arg}' and preset={kwargs['preset']!r} disagree; "
                             "give the preset once")
        kwargs["preset"] = preset
    return DPAgent(env, **kwargs)


register_agent("dp", _dp_factory, action_mode=None, vehicles=("bev", "volt"),
               argument="PRESET")

try:  # tell the harness which action mode to build the env with (see evgym.agents.rule_agents)
    from evgym.agents.rule_agents import PREFERRED_ACTION_MODES

    PREFERRED_ACTION_MODES.setdefault(("dp", "volt"), "mode+power")
    PREFERRED_ACTION_MODES.setdefault(("dp", "bev"), "gear+regen")
except ImportError:  # pragma: no cover - the rule agents are always there
    pass
