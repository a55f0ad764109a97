"""Run a vehicle over a drive cycle with a controller, and summarise the energy.

``simulate_bev`` and ``simulate_volt`` loop over the time steps of the cycle (never
over vehicles: every step is one batched physics call) and return a
:class:`SimResult` with the full per-step trace, from which the summary, the energy
breakdown and the energy audit are computed. ``simulate`` picks the right one from
the parameter type.

The energy audit (docs/design.md "Energy audit") is per vehicle type: a result carries
the trace names of its energy *sources* (what enters: fuel, the cells' OCV x I,
demand the powertrain could not meet) and *sinks* (losses, road work, storage
changes), and the residual sum(sources) - sum(sinks) is reported relative to the
energy entering (positive part of the ``audit_scale`` signals: fuel, the cells'
release, unmet demand).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from evgym.controllers.bev import best_gear, max_regen
from evgym.controllers.volt import volt_supervisor
from evgym.cycles import DriveCycle
from evgym.errors import EvgymUserError
from evgym.vehicles.bev import BEVControls, BEVParams, StepDemand, bev_step, initial_state
from evgym.vehicles.volt import (
    ENGINE_TO_BATTERY_EFFICIENCY,
    MODE_NAMES,
    VOLT_AUDIT_SINKS,
    VOLT_AUDIT_SOURCES,
    VoltParams,
    volt_step,
    warm_state,
)
from evgym.vehicles.volt import initial_state as volt_initial_state

J_PER_WH = 3600.0

# Sinks of the BEV energy audit, in the order they are reported.
AUDIT_SINKS = (
    "batt_loss_w", "rolling_power_w", "aero_power_w", "grade_power_w", "kinetic_power_w",
    "friction_brake_w", "sync_power_w", "gearbox_loss_w", "mot_loss_w", "inv_loss_w",
    "accessory_w", "hvac_w",
)
# Sources of the BEV energy audit: the cells, and what the powertrain could not deliver.
BEV_AUDIT_SOURCES = ("cell_power_w", "unmet_wheel_w", "unmet_batt_w")
# Energy entering, the audit's normaliser: positive part of these signals (the
# cells' release, and demand the powertrain could not meet: without the latter a
# run that meets little of its demand would divide by almost nothing).
BEV_AUDIT_SCALE = ("cell_power_w", "unmet_wheel_w", "unmet_batt_w")

# SOC correction of charge-sustaining fuel (SAE J1711 style). The battery energy
# change (nominal pack energy x delta SOC) is converted to the fuel the engine would
# have burnt to put it back (or saved by using it) through the engine -> generator ->
# inverter -> battery path. ASSUMPTION: 0.35 engine brake efficiency (the best BSFC
# of configs/vehicles/volt_gen2.yaml, 237 g/kWh at 42.6 MJ/kg, is 0.357) x 0.90
# generator (MGA) and inverter x 0.95 battery charge efficiency = 0.30.
# SAE J1711: a charge-sustaining test needs no correction when the net battery energy
# change is within 1 % of the fuel energy.
J1711_NEC_TOLERANCE = 0.01
SOC_CORRECTION_METHOD = (
    "SAE J1711-style: fuel + nominal battery energy x (initial SOC - final SOC) / "
    "(fuel LHV x engine-to-battery efficiency)")


@dataclass
class SimResult:
    """Trace of one run (``trace``: name -> array (n_steps, batch)) and its audit."""

    vehicle: str
    cycle: DriveCycle
    dt_s: float
    trace: dict[str, np.ndarray]  # name -> (n_steps, batch)
    initial_soc: np.ndarray
    meta: dict = field(default_factory=dict)
    audit_sources: tuple[str, ...] = BEV_AUDIT_SOURCES
    audit_sinks: tuple[str, ...] = AUDIT_SINKS
    audit_scale: tuple[str, ...] = BEV_AUDIT_SCALE

    def total_wh(self, name: str) -> np.ndarray:
        return self.trace[name].sum(axis=0) * self.dt_s / J_PER_WH

    def positive_wh(self, name: str) -> np.ndarray:
        return np.clip(self.trace[name], 0, None).sum(axis=0) * self.dt_s / J_PER_WH

    @property
    def distance_km(self) -> float:
        return self.cycle.distance_km

    @property
    def step_time_s(self) -> np.ndarray:
        """Start time of every step, from 0 at the start of the cycle."""
        t = self.cycle.time_s - self.cycle.time_s[0]
        return t[:-1]

    def step_residual_w(self) -> np.ndarray:
        """Per-step power balance sum(sources) - sum(sinks), (n_steps, batch) in W."""
        src = sum(np.asarray(self.trace[k], dtype=float) for k in self.audit_sources)
        snk = sum(np.asarray(self.trace[k], dtype=float) for k in self.audit_sinks)
        return src - snk

    def audit_scale_wh(self) -> np.ndarray:
        """Energy entering over the run (positive part of ``audit_scale``), Wh."""
        return np.maximum(sum(self.positive_wh(k) for k in self.audit_scale), 1e-9)

    def audit_error(self) -> np.ndarray:
        """Relative energy-audit residual per vehicle of the batch.

        (sum of the sources - sum of the sinks) over the run, divided by the energy
        released (BEV: by the cells when driving; Volt: fuel + cells when driving).
        BEV: cells (OCV I) + unmet = battery loss + road work + losses + accessories
        + friction + change in kinetic and potential energy.
        """
        lhs = sum(self.total_wh(k) for k in self.audit_sources)
        rhs = sum(self.total_wh(k) for k in self.audit_sinks)
        return (lhs - rhs) / self.audit_scale_wh()

    def breakdown_wh(self, index: int = 0) -> dict[str, float]:
        t = self.trace
        pos = {k: float(np.clip(t[k][:, index], 0, None).sum() * self.dt_s / J_PER_WH)
               for k in ("rolling_power_w", "aero_power_w")}
        out = {
            "road_rolling": pos["rolling_power_w"],
            "road_aero": pos["aero_power_w"],
            "grade_net": float(self.total_wh("grade_power_w")[index]),
            "kinetic_net": float(self.total_wh("kinetic_power_w")[index]),
            "machine_loss": float(self.total_wh("mot_loss_w")[index]),
            "inverter_loss": float(self.total_wh("inv_loss_w")[index]),
            "gearbox_loss": float(self.total_wh("gearbox_loss_w")[index]),
            "shift_sync": float(self.total_wh("sync_power_w")[index]),
            "battery_loss": float(self.total_wh("batt_loss_w")[index]),
            "accessories": float(self.total_wh("accessory_w")[index]),
            "hvac": float(self.total_wh("hvac_w")[index]),
            "friction_braking": float(self.total_wh("friction_brake_w")[index]),
            "regenerated": float(-np.clip(t["batt_power_w"][:, index], None, 0).sum()
                                 * self.dt_s / J_PER_WH),
        }
        return out

    def unmet_energy_wh(self, index: int = 0) -> float:
        """Traction the powertrain could not deliver + battery power it could not supply."""
        return float(self.total_wh("unmet_wheel_w")[index]
                     + np.clip(self.trace["unmet_batt_w"][:, index], 0, None).sum()
                     * self.dt_s / J_PER_WH)

    def summary(self, index: int = 0) -> dict:
        batt_wh = float(self.total_wh("batt_power_w")[index])
        dist = self.distance_km
        shifts = int(self.trace["shifted"][:, index].sum())
        return {
            "vehicle": self.vehicle,
            "cycle": self.cycle.name,
            "distance_km": dist,
            "duration_s": self.cycle.duration_s,
            "battery_energy_wh": batt_wh,
            "wh_per_km": batt_wh / dist if dist > 0 else float("nan"),
            "initial_soc": float(self.initial_soc[index]),
            "final_soc": float(self.trace["soc"][-1, index]),
            "shifts": shifts,
            "unmet_energy_wh": self.unmet_energy_wh(index),
            "energy_audit_error": float(self.audit_error()[index]),
            "breakdown": self.breakdown_wh(index),
            **self.meta,
        }


Controller = Callable[..., BEVControls]


def _stack_trace(rows) -> dict[str, np.ndarray]:
    return {name: np.stack([np.asarray(getattr(r, name)) for r in rows])
            for name in rows[0]._fields}


def cycle_demands(cycle: DriveCycle, batch: int, ambient_c: float | None):
    """Per-step StepDemand for a batch of identical vehicles on ``cycle``."""
    steps = cycle.step_arrays()
    dt = float(np.median(steps["dt_s"]))
    if not np.allclose(steps["dt_s"], dt):
        d = np.asarray(steps["dt_s"])
        k = int(np.argmax(~np.isclose(d, dt)))
        raise EvgymUserError(
            f"cycle '{cycle.name}' ({cycle.source}) is not uniformly sampled: steps from "
            f"{d.min():g} to {d.max():g} s, the first uneven one of {d[k]:g} s at "
            f"t = {float(cycle.time_s[k]):g} s; resample it (cycle.resample(dt_s), "
            "`evgym simulate --dt`)")
    amb = steps.get("ambient_c")
    if ambient_c is not None or amb is None:
        amb = np.full(len(steps["v0_mps"]), 20.0 if ambient_c is None else float(ambient_c))
    ones = np.ones(batch)
    for k in range(len(steps["v0_mps"])):
        yield StepDemand(steps["v0_mps"][k] * ones, steps["v1_mps"][k] * ones,
                         steps["grade"][k] * ones, amb[k] * ones, dt, trip_time_s=k * dt)


def _check_init_soc(init_soc, params) -> float:
    """A starting SOC the battery can drive from: a fraction above the vehicle's
    ``soc_min`` (as the envs require; at or below it the battery cannot discharge and
    every traction demand would go unmet)."""
    try:
        x = float(init_soc)
    except (TypeError, ValueError):
        raise EvgymUserError(f"init_soc is a fraction in [0, 1], got {init_soc!r}") from None
    if isinstance(init_soc, bool) or not (np.isfinite(x) and 0.0 <= x <= 1.0):
        raise EvgymUserError(f"init_soc is a fraction in [0, 1], got {init_soc!r}")
    soc_min = params.battery.soc_min
    if x <= soc_min:
        raise EvgymUserError(f"init_soc {x:g} is at or below {params.name}'s soc_min "
                             f"({soc_min:g}): the battery could not discharge, so every traction "
                             "demand would go unmet; start above it")
    return x


def simulate_bev(params: BEVParams, cycle: DriveCycle, controller: Controller, *,
                 init_soc: float = 0.9, ambient_c: float | None = None,
                 batt_temp_c: float | None = None, batch: int = 1) -> SimResult:
    """Drive ``cycle`` with ``controller(params, state, demand) -> BEVControls``.

    ambient_c: degC (None: the cycle's ``ambient_c`` column, else 20); the battery
    starts at the first step's ambient temperature unless ``batt_temp_c`` is given
    (a vehicle soaked at ambient, as :func:`simulate_volt`)."""
    init_soc = _check_init_soc(init_soc, params)
    if ambient_c is not None:
        t0 = float(ambient_c)
    else:
        t0 = 20.0 if cycle.ambient_c is None else float(cycle.ambient_c[0])
    state = initial_state(params, batch, soc=init_soc,
                          temp_c=t0 if batt_temp_c is None else batt_temp_c)
    rows = []
    dt = None
    for demand in cycle_demands(cycle, batch, ambient_c):
        dt = demand.dt_s
        res, state = bev_step(params, state, demand, controller(params, state, demand))
        rows.append(res)
    return SimResult(vehicle=params.name, cycle=cycle, dt_s=dt, trace=_stack_trace(rows),
                     initial_soc=np.full(batch, init_soc))


def epa_range(params: BEVParams, controller: Controller, *, init_soc: float = 0.9) -> dict:
    """EPA two-cycle range: 55 % UDDS + 45 % HWFET consumption, divided by 0.7.

    Range = nominal pack energy / adjusted consumption, as bolt_bev_model_validated
    does (it uses the 60 kWh nominal energy).
    """
    from evgym.cycles import load_cycle

    out = {}
    for name in ("udds", "hwfet"):
        sim = simulate_bev(params, load_cycle(name), controller, init_soc=init_soc)
        out[f"{name}_wh_per_km"] = sim.summary()["wh_per_km"]
    combined = 0.55 * out["udds_wh_per_km"] + 0.45 * out["hwfet_wh_per_km"]
    adjusted = combined / 0.7
    energy_wh = params.battery.nominal_energy_wh
    return {"vehicle": params.name, **out, "combined_wh_per_km": combined,
            "adjusted_wh_per_km": adjusted, "nominal_energy_kwh": energy_wh / 1000.0,
            "range_km": energy_wh / adjusted}


# --------------------------------------------------------------------------- Volt PHEV


def soc_fuel_equivalent_g(delta_soc, nominal_energy_wh: float, lhv_j_per_kg: float,
                          efficiency: float = ENGINE_TO_BATTERY_EFFICIENCY):
    """Fuel (g) equivalent to a battery SOC drop ``delta_soc`` (initial - final).

    nominal energy x delta SOC is the battery energy used (negative: stored); the
    engine would have needed that energy / (LHV x ``efficiency``) of fuel to put it
    back through the engine -> generator -> battery path.
    """
    if not 0.0 < efficiency <= 1.0:
        raise ValueError(f"efficiency must be in (0, 1], got {efficiency!r}")
    energy_j = np.asarray(delta_soc, dtype=float) * nominal_energy_wh * J_PER_WH
    return energy_j / (lhv_j_per_kg * efficiency) * 1e3


def soc_corrected_fuel_g(fuel_g, initial_soc, final_soc, nominal_energy_wh: float,
                         lhv_j_per_kg: float, efficiency: float = ENGINE_TO_BATTERY_EFFICIENCY):
    """Charge-sustaining fuel corrected to zero SOC change (SAE J1711 style)."""
    delta = np.asarray(initial_soc, dtype=float) - np.asarray(final_soc, dtype=float)
    return np.asarray(fuel_g, dtype=float) + soc_fuel_equivalent_g(
        delta, nominal_energy_wh, lhv_j_per_kg, efficiency)


# Volt energy entering, the audit's normaliser: fuel energy + cells while discharging
# + unmet demand.
VOLT_AUDIT_SCALE = ("fuel_power_w", "cell_power_w", "unmet_wheel_w", "unmet_batt_w")
PENALTY_TRACES = {"catalyst": "pen_catalyst_g", "cold_start": "pen_cold_start_g",
                  "cranking": "pen_cranking_g", "transient": "pen_transient_g"}
VOLT_RUN_MODES = ("cs", "cd")
CD_INITIAL_SOC = 0.9  # top of the Volt's usable window ([FASTSim] max_soc 0.90)


@dataclass
class VoltSimResult(SimResult):
    """A Volt run: the trace plus what its summary needs (parameters, start state)."""

    audit_sources: tuple[str, ...] = VOLT_AUDIT_SOURCES
    audit_sinks: tuple[str, ...] = VOLT_AUDIT_SINKS
    audit_scale: tuple[str, ...] = VOLT_AUDIT_SCALE
    params: VoltParams | None = None
    run_mode: str = "cs"
    cold_start: bool = True
    ambient_c: float = 22.0
    initial_coolant_c: np.ndarray | None = None
    initial_catalyst_c: np.ndarray | None = None

    def _p(self):
        if self.params is None:
            raise ValueError("VoltSimResult.params is needed for the summary")
        return self.params

    def fuel_g(self) -> np.ndarray:
        return self.trace["fuel_g"].sum(axis=0)

    def catalyst_lightoff(self, index: int = 0) -> tuple[float | None, float | None]:
        """(cycle time, time after the first engine start) when the catalyst first
        reaches light-off after the first engine start, in s; (None, None) if never.

        Catalyst temperatures in the trace are at the end of each step. If the
        catalyst is already at light-off when the engine first starts (warm start),
        light-off is the start of that step (0 s after the start).
        """
        t = self.trace
        lo = self._p().penalties.catalyst_light_off_c
        started = np.nonzero(t["engine_started"][:, index])[0]
        if started.size == 0:
            return None, None
        k0 = int(started[0])
        t_step = self.step_time_s
        if k0 > 0:
            cat_before = t["catalyst_c"][k0 - 1, index]
        else:
            cat_before = (None if self.initial_catalyst_c is None
                          else self.initial_catalyst_c[index])
        if cat_before is not None and cat_before >= lo:
            return float(t_step[k0]), 0.0
        hit = np.nonzero(t["catalyst_c"][k0:, index] >= lo)[0]
        if hit.size == 0:
            return None, None
        t_end = float(t_step[k0 + int(hit[0])] + self.dt_s)
        return t_end, t_end - float(t_step[k0])

    def breakdown_wh(self, index: int = 0) -> dict[str, float]:
        """Energy flows over the run (Wh). Sources: fuel_energy, cells_net, unmet;
        every other key but the informative ones (engine_brake_work, penalty_fuel_energy,
        regenerated, battery_charged, battery_terminal_net) is a sink, and the sinks
        add up to the sources (the audit)."""
        t = self.trace
        dt = self.dt_s

        def tot(k):
            return float(self.total_wh(k)[index])

        lhv = self._p().engine.fuel_lhv_j_per_kg
        pen_g = sum(t[k][:, index].sum() for k in PENALTY_TRACES.values())
        braking = t["wheel_power_w"][:, index] < 0.0
        charge = np.clip(t["batt_power_w"][:, index], None, 0.0)
        return {
            # sources
            "fuel_energy": tot("fuel_power_w"),
            "cells_net": tot("cell_power_w"),
            "unmet": tot("unmet_wheel_w") + tot("unmet_batt_w"),
            # sinks
            "engine_loss": tot("engine_loss_w"),
            "mga_loss": tot("mga_loss_w"),
            "mgb_loss": tot("mgb_loss_w"),
            "inverter_loss": tot("tpim_a_loss_w") + tot("tpim_b_loss_w"),
            "final_drive_loss": tot("final_drive_loss_w"),
            "drive_unit_inertia_net": tot("inertia_power_w"),
            "drive_unit_sync_net": tot("rotor_sync_w"),
            "aux_pump": tot("aux_pump_w"),
            "accessories": tot("accessory_w"),
            "hvac": tot("hvac_w"),
            "battery_loss": tot("batt_loss_w"),
            "road_rolling": tot("rolling_power_w"),
            "road_aero": tot("aero_power_w"),
            "grade_net": tot("grade_power_w"),
            "kinetic_net": tot("kinetic_power_w"),
            "friction_braking": tot("friction_brake_w"),
            # informative (not part of the balance)
            "machine_loss": tot("mga_loss_w") + tot("mgb_loss_w"),
            "engine_brake_work": tot("engine_power_w"),
            "penalty_fuel_energy": float(pen_g * 1e-3 * lhv / J_PER_WH),
            "battery_terminal_net": tot("batt_power_w"),
            "regenerated": float(-(charge * braking).sum() * dt / J_PER_WH),
            "battery_charged": float(-charge.sum() * dt / J_PER_WH),
        }

    def summary(self, index: int = 0) -> dict:
        p = self._p()
        t = self.trace
        dt = self.dt_s
        lhv = p.engine.fuel_lhv_j_per_kg
        dist = self.distance_km
        fuel_g = float(t["fuel_g"][:, index].sum())
        fuel_j = fuel_g * 1e-3 * lhv
        batt_wh = float(self.total_wh("batt_power_w")[index])
        soc0 = float(self.initial_soc[index])
        soc1 = float(t["soc"][-1, index])
        nominal_wh = p.battery.nominal_energy_wh
        d_energy_wh = nominal_wh * (soc0 - soc1)
        equiv_g = float(soc_fuel_equivalent_g(soc0 - soc1, nominal_wh, lhv))
        nec_ratio = (d_energy_wh * J_PER_WH / fuel_j) if fuel_j > 0 else None
        modes = np.asarray(t["mode"][:, index])
        lightoff, lightoff_after = self.catalyst_lightoff(index)
        return {
            "vehicle": self.vehicle,
            "cycle": self.cycle.name,
            "mode": self.run_mode,
            "cold_start": bool(self.cold_start),
            "ambient_c": float(self.ambient_c),
            "distance_km": dist,
            "duration_s": self.cycle.duration_s,
            "fuel_g": fuel_g,
            "fuel_mj": fuel_j / 1e6,
            "fuel_g_per_km": fuel_g / dist if dist > 0 else float("nan"),
            "soc_corrected_fuel_g": fuel_g + equiv_g,
            "soc_correction": {
                "method": SOC_CORRECTION_METHOD,
                "engine_to_battery_efficiency": ENGINE_TO_BATTERY_EFFICIENCY,
                "fuel_lhv_j_per_kg": lhv,
                "nominal_energy_wh": nominal_wh,
                "delta_soc": soc0 - soc1,
                "battery_energy_delta_wh": d_energy_wh,
                "fuel_equivalent_g": equiv_g,
                "net_energy_change_ratio": nec_ratio,
                "within_j1711_tolerance": (None if nec_ratio is None
                                           else bool(abs(nec_ratio) <= J1711_NEC_TOLERANCE)),
            },
            "battery_energy_wh": batt_wh,
            "wh_per_km": batt_wh / dist if dist > 0 else float("nan"),
            "initial_soc": soc0,
            "final_soc": soc1,
            "target_soc": p.charge_sustaining.target_soc,
            "mode_time_s": {name: float((modes == k).sum() * dt)
                            for k, name in enumerate(MODE_NAMES)},
            "mode_switches": int(t["switched"][:, index].sum()),
            "engine_starts": int(t["engine_started"][:, index].sum()),
            "engine_on_s": float(t["engine_on"][:, index].sum() * dt),
            "penalties_g": {name: float(t[k][:, index].sum())
                            for name, k in PENALTY_TRACES.items()},
            "catalyst_lightoff_s": lightoff,
            "catalyst_lightoff_after_start_s": lightoff_after,
            "final_coolant_c": float(t["coolant_c"][-1, index]),
            "final_catalyst_c": float(t["catalyst_c"][-1, index]),
            "limit_steps": int(t["limit_hit"][:, index].sum()),
            "unmet_energy_wh": self.unmet_energy_wh(index),
            "energy_audit_error": float(self.audit_error()[index]),
            "breakdown": self.breakdown_wh(index),
            **self.meta,
        }


def simulate_volt(params, cycle: DriveCycle, controller=None, *, mode: str = "cs",
                  cold_start: bool = True, init_soc: float | None = None,
                  ambient_c: float | None = 22.0, batch: int = 1) -> VoltSimResult:
    """Drive ``cycle`` with the Volt: ``controller(params, state, demand) -> VoltControls``.

    controller: defaults to the rule-based supervisor
    (:func:`evgym.controllers.volt.volt_supervisor`). mode: ``"cs"`` (charge sustaining,
    from the target SOC ``params.charge_sustaining.target_soc``) or ``"cd"`` (charge
    depleting, from SOC 0.9); it sets the default ``init_soc`` and labels the run,
    the controller decides what the powertrain does. cold_start: coolant and
    catalyst start at ambient (else warm: coolant at the thermostat, catalyst above
    light-off). ambient_c: degC, also the initial battery, coolant and catalyst
    temperature of a cold start (``None``: the cycle's ambient column, else 22).
    """
    if not isinstance(params, VoltParams):
        raise TypeError(f"simulate_volt needs VoltParams, got {type(params).__name__}")
    if mode not in VOLT_RUN_MODES:
        raise ValueError(f"mode must be one of {', '.join(map(repr, VOLT_RUN_MODES))}, "
                         f"got {mode!r}")
    if int(batch) < 1:
        raise ValueError(f"batch must be >= 1, got {batch!r}")
    batch = int(batch)
    if controller is None:
        controller = volt_supervisor
    if init_soc is None:
        init_soc = params.charge_sustaining.target_soc if mode == "cs" else CD_INITIAL_SOC
    init_soc = _check_init_soc(init_soc, params)
    if ambient_c is None:
        amb_col = cycle.ambient_c
        ambient_c = 22.0 if amb_col is None else None
        t0 = 22.0 if amb_col is None else float(amb_col[0])
    else:
        ambient_c = float(ambient_c)
        if not np.isfinite(ambient_c):
            raise ValueError(f"ambient_c must be finite, got {ambient_c!r}")
        t0 = ambient_c
    make = volt_initial_state if cold_start else warm_state
    state = make(params, batch, soc=init_soc, temp_c=t0)
    cool0, cat0 = state.coolant_c.copy(), state.catalyst_c.copy()
    rows = []
    dt = None
    for demand in cycle_demands(cycle, batch, ambient_c):
        dt = demand.dt_s
        res, state = volt_step(params, state, demand, controller(params, state, demand))
        rows.append(res)
    return VoltSimResult(vehicle=params.name, cycle=cycle, dt_s=dt, trace=_stack_trace(rows),
                         initial_soc=np.full(batch, init_soc), params=params, run_mode=mode,
                         cold_start=bool(cold_start), ambient_c=t0,
                         initial_coolant_c=cool0, initial_catalyst_c=cat0)


def default_bev_controller(params: BEVParams):
    """best-gear for multi-speed BEVs, max-regen for single-speed ones."""
    return best_gear if params.n_gears > 1 else max_regen


def simulate(params, cycle: DriveCycle, controller=None, **kw) -> SimResult:
    """Simulate any bundled vehicle type: dispatches on the parameter class.

    BEVParams -> :func:`simulate_bev` (controller default: best-gear for multi-speed,
    max-regen otherwise); VoltParams -> :func:`simulate_volt` (default: the rule-based
    supervisor). Keyword arguments go to the function chosen.
    """
    if isinstance(params, BEVParams):
        return simulate_bev(params, cycle, controller or default_bev_controller(params), **kw)
    if isinstance(params, VoltParams):
        return simulate_volt(params, cycle, controller, **kw)
    raise TypeError(f"no simulator for {type(params).__name__} "
                    "(expected BEVParams or VoltParams)")
