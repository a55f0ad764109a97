"""Replay a measured log through the model, batched over parameter sets.

Each log is driven on its own speed, grade and ambient temperature. The batch
axis carries parameter perturbations (docs/design.md: "batch = parameter
perturbations for sensitivities"): B vehicles that differ only in a few scalars
are stacked into one parameter object (:func:`~evgym.discrepancy.effects.stack_params`)
and stepped together, so the sensitivities of every effect cost one batched run.

Controls are the same for every member of the batch, so that a control
difference never masquerades as physics:

- ``controls="log"`` (default when the log has them): the Volt's logged mode and
  engine power (speed x torque), as volt_gen2_energy_thesis does in its
  validation; a two-speed BEV's logged gear. Regeneration is always the
  maximum the vehicle allows (the fraction is not logged).
- ``controls="model"``: the vehicle's default controller decides, run once on the
  first (nominal) member of the batch; the others replay its commands.

Heater and A/C power: by default the vehicle's own HVAC model (from the ambient
temperature) decides, so that the discrepancy workflow can find a missing or
wrong ``hvac_load``. ``inputs_from_log(..., hvac="log")`` (what ``evgym
validate`` does for a BEV) drives the replay with the log's measured ``hvac_w``
instead, where the log has it; the ambient temperature still sets the air density,
the battery's surroundings and every other temperature effect.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from evgym.controllers.volt import volt_supervisor
from evgym.discrepancy.effects import map_batch_leaves, vehicle_kind
from evgym.discrepancy.schema import COLUMNS
from evgym.errors import EvgymUserError
from evgym.physics.auxiliaries import hvac_power_w
from evgym.vehicles.bev import BEVControls, BEVParams, StepDemand, bev_step
from evgym.vehicles.bev import initial_state as bev_initial_state

__all__ = ["ReplayInputs", "inputs_from_log", "run_logs", "run_model", "MODEL_SIGNALS"]

# What a replay returns per step, by vehicle kind (canonical log names).
MODEL_SIGNALS = {
    "bev": ("batt_current_a", "batt_voltage_v", "soc", "batt_power_w", "hvac_w", "gear"),
    "volt": ("batt_current_a", "batt_voltage_v", "soc", "batt_power_w", "hvac_w",
             "fuel_rate_gps", "coolant_c", "catalyst_c", "eng_speed_radps", "eng_torque_nm",
             "mode"),
}


@dataclass(frozen=True)
class ReplayInputs:
    """What the model needs from a log (N steps of ``dt_s``)."""

    speed_mps: np.ndarray  # N + 1 grid points
    grade: np.ndarray  # N
    ambient_c: np.ndarray  # N
    dt_s: float
    initial: dict[str, float] = field(default_factory=dict)  # soc, coolant_c, catalyst_c...
    controls: dict[str, np.ndarray] = field(default_factory=dict)  # mode, eng_power_w, gear
    name: str = "log"
    hvac_w: np.ndarray | None = None  # N, measured heater + A/C power (BEV); None: the model's

    @property
    def n_steps(self) -> int:
        return len(self.grade)


def inputs_from_log(glog, vehicle, controls: str = "auto", hvac: str = "model") -> ReplayInputs:
    """Replay inputs from a :class:`~evgym.discrepancy.logs.GriddedLog`.

    controls: ``"log"`` (error if the log lacks them), ``"model"``, or ``"auto"``
    (the log's when it has them). hvac: ``"model"`` (the vehicle's HVAC model) or
    ``"log"`` (the log's ``hvac_w`` where it has one, else the model's; BEV only).
    """
    if controls not in ("auto", "log", "model"):
        raise ValueError(f"controls must be 'auto', 'log' or 'model', got {controls!r}")
    if hvac not in ("model", "log"):
        raise ValueError(f"hvac must be 'model' or 'log', got {hvac!r}")
    sig = glog.signals
    ctrl: dict[str, np.ndarray] = {}
    kind = vehicle_kind(vehicle)
    if kind == "volt":
        have = all(k in sig for k in ("mode", "eng_speed_radps", "eng_torque_nm"))
        if controls == "log" and not have:
            raise EvgymUserError(f"log '{glog.name}' ({glog.source}) has no mode / eng_speed / "
                                 "eng_torque columns to replay the Volt's controls from")
        if have and controls != "model":
            ctrl["mode"] = np.rint(np.asarray(sig["mode"])).astype(np.int64)
            ctrl["eng_power_w"] = np.maximum(
                np.asarray(sig["eng_speed_radps"]) * np.asarray(sig["eng_torque_nm"]), 0.0)
    else:
        have = "gear" in sig and vehicle.n_gears > 1
        if controls == "log" and vehicle.n_gears > 1 and not have:
            raise EvgymUserError(f"log '{glog.name}' ({glog.source}) has no gear column")
        if have and controls != "model":
            ctrl["gear"] = np.rint(np.asarray(sig["gear"])).astype(np.int64)
    speed = np.asarray(glog.speed_mps, dtype=float)
    if kind == "bev" and "mot_speed_radps" in glog.points:
        # as bev_calibration_from_can does: the vehicle speed from the motor speed
        # (1 rpm resolution) through the reduction ratio, much finer than the
        # speed signal (1 km/h); the gear of the step that starts at each point
        gear = (np.rint(np.asarray(sig["gear"])).astype(np.int64) if "gear" in sig
                else np.zeros(glog.n_steps, dtype=np.int64))
        gear = np.clip(np.concatenate([gear, gear[-1:]]), 0, vehicle.n_gears - 1)
        ratio = np.asarray(vehicle.gearbox.ratios, dtype=float)[gear]
        speed = np.asarray(glog.points["mot_speed_radps"]) * (
            vehicle.gearbox.wheel_radius_m / ratio)
        # below one count of the motor-speed sensor the car stands still: sensor noise
        # around 0 rpm must not read as creeping (it would book drive losses at rest)
        one_count = COLUMNS["mot_speed_radps"].resolution * vehicle.gearbox.wheel_radius_m / ratio
        speed = np.where(speed < one_count, 0.0, speed)
    elif "wheel_speed_radps" in glog.points:
        radius = (vehicle.gearbox.wheel_radius_m if kind == "bev"
                  else vehicle.drive_unit.wheel_radius_m)
        w = np.asarray(glog.points["wheel_speed_radps"])
        speed = np.where(w < COLUMNS["wheel_speed_radps"].resolution, 0.0, w * radius)
    if "soc" not in glog.initial:
        raise EvgymUserError(f"log '{glog.name}' ({glog.source}) has no soc column: the replay "
                             "needs the initial state of charge")
    hvac_w = None
    if hvac == "log" and "hvac_w" in sig:
        if kind != "bev":
            raise ValueError("hvac='log' drives a BEV's replay; the Volt's heater is "
                             "part of its engine and coolant model")
        hvac_w = np.asarray(sig["hvac_w"], dtype=float)
    return ReplayInputs(speed_mps=speed,
                        grade=np.asarray(glog.grade, dtype=float),
                        ambient_c=np.asarray(glog.ambient_c, dtype=float),
                        dt_s=float(glog.dt_s), initial=dict(glog.initial), controls=ctrl,
                        name=glog.name, hvac_w=hvac_w)


def _batch_of(params) -> int:
    """Batch size implied by array-valued leaves of a stacked parameter object."""
    sizes = set()

    def size(v):
        sizes.add(v.shape[0])
        return v

    map_batch_leaves(params, size)
    if len(sizes) > 1:
        raise ValueError(f"stacked parameters disagree on the batch size: {sorted(sizes)}")
    return sizes.pop() if sizes else 1


def _needed_controls(params) -> tuple[str, ...]:
    if vehicle_kind(params) == "volt":
        return ("mode", "eng_power_w")
    return ("gear",) if params.n_gears > 1 else ()


def run_model(params, inputs: ReplayInputs, batch: int | None = None,
              record: tuple[str, ...] | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """Drive one log's ``inputs`` with ``params`` (one vehicle or a stacked batch).

    Returns ``(signals, controls)``: signals maps each name of
    :data:`MODEL_SIGNALS` (or ``record``) to an array (B, N); controls are the
    per-step commands used (from the inputs, or decided by the default
    controller on the nominal member and replayed by the others).
    """
    b = _batch_of(params) if batch is None else int(batch)
    sig, ctrl = run_logs(params, [inputs], b, record=record)
    return sig[0], {k: v[0] for k, v in ctrl.items()}


def run_logs(params, inputs: list[ReplayInputs], members: int,
             record: tuple[str, ...] | None = None):
    """Every log times every parameter set in one batched run.

    ``params`` is stacked over ``members`` parameter sets (or a single vehicle
    with members=1). The batch is log-major: member m of log l is row l * members + m.
    Logs of different length are padded with standstill and cut again.
    Returns (per log: signal -> (members, N_l); controls: name -> (L, N_max)).
    """
    kind = vehicle_kind(params)
    names = MODEL_SIGNALS[kind] if record is None else record
    L, P = len(inputs), int(members)
    dts = {float(i.dt_s) for i in inputs}
    if len(dts) != 1:
        raise EvgymUserError(f"logs replayed together need one step size, got {sorted(dts)}")
    dt = dts.pop()
    n_max = max(i.n_steps for i in inputs)

    def pad(arr, n, fill):
        arr = np.asarray(arr, dtype=float)
        return np.concatenate([arr, np.full(n - len(arr), fill)]) if len(arr) < n else arr

    speed = np.stack([pad(i.speed_mps, n_max + 1, 0.0) for i in inputs])
    grade = np.stack([pad(i.grade, n_max, 0.0) for i in inputs])
    amb = np.stack([pad(i.ambient_c, n_max, float(i.ambient_c[-1])) for i in inputs])
    # logged climate power where given (NaN: the vehicle's HVAC model for that row)
    hvac = (np.stack([pad(i.hvac_w if i.hvac_w is not None else np.full(i.n_steps, np.nan),
                          n_max, 0.0) for i in inputs])
            if any(i.hvac_w is not None for i in inputs) else None)
    if hvac is not None and kind != "bev":
        raise ValueError("a logged hvac_w drives only a BEV's replay")
    needed = _needed_controls(params)
    have = all(all(k in i.controls for k in needed) for i in inputs)
    if have and needed:
        ctrl = {k: np.stack([pad(i.controls[k], n_max, 0.0) for i in inputs]) for k in needed}
    elif needed:  # the nominal member decides for every member
        nominal = _member(params, 0) if P > 1 or _batch_of(params) > 1 else params
        run = _bev_run if kind == "bev" else _volt_run
        _, ctrl = run(nominal, speed, grade, amb, dt, _initial(inputs, 1), None, (),
                      **({"hvac": hvac} if hvac is not None else {}))
    else:
        ctrl = {}
    rep = np.repeat(np.arange(L), P)  # row -> log
    run = _bev_run if kind == "bev" else _volt_run
    out, used = run(_tile(params, L, P), speed[rep], grade[rep], amb[rep], dt,
                    _initial(inputs, P), {k: v[rep] for k, v in ctrl.items()} if ctrl else None,
                    names, **({"hvac": hvac[rep]} if hvac is not None else {}))
    per_log = []
    for li, i in enumerate(inputs):
        rows = slice(li * P, (li + 1) * P)
        per_log.append({n: out[n][rows, :i.n_steps] for n in names})
    if ctrl:
        used = ctrl
    return per_log, {k: np.asarray(v)[::P] if v.shape[0] == L * P else v
                     for k, v in used.items()}


def _initial(inputs: list[ReplayInputs], reps: int) -> dict[str, np.ndarray]:
    keys = set().union(*(i.initial.keys() for i in inputs))
    out = {}
    for k in keys:
        vals = [float(i.initial.get(k, np.nan)) for i in inputs]
        out[k] = np.repeat(np.asarray(vals), reps)
    out["_amb0"] = np.repeat(np.asarray([float(i.ambient_c[0]) for i in inputs]), reps)
    return out


def _tile(params, L: int, P: int):
    """Stacked parameters over P members -> over L * P rows (log-major)."""
    if L == 1:
        return params
    return map_batch_leaves(params, lambda v: np.tile(v, L) if v.shape[0] == P else v)


def _member(params, i: int):
    """Member ``i`` of a stacked parameter object (scalars everywhere)."""
    return map_batch_leaves(params, lambda v: float(v[i]))


def _pick(init, key, default):
    v = init.get(key)
    if v is None:
        return default
    return np.where(np.isfinite(v), v, default)


def _bev_run(p: BEVParams, speed, grade, amb, dt, init, ctrl, names, hvac=None):
    b, n = grade.shape
    gear0 = ctrl["gear"][:, 0].astype(np.int64) if ctrl else 0
    state = bev_initial_state(p, b, soc=init["soc"],
                              temp_c=_pick(init, "batt_temp_c", init["_amb0"]), gear=gear0)
    controller = None
    if ctrl is None:
        from evgym.simulate import default_bev_controller

        controller = default_bev_controller(p)
    rows = {k: [] for k in names}
    gears = []
    ones = np.ones(b)
    # the cabin warm-up of the HVAC model starts from the log's cabin temperature at
    # its start, or (NaN) from a cabin soaked at the ambient; the log starts the trip
    cabin0 = _pick(init, "cabin_c", np.full(b, np.nan))
    for k in range(n):
        h = None
        if hvac is not None:
            h = hvac[:, k]
            missing = np.isnan(h)
            if missing.any():
                h = np.where(missing, hvac_power_w(p.aux, amb[:, k], k * dt, dt, cabin0), h)
        d = StepDemand(speed[:, k], speed[:, k + 1], grade[:, k], amb[:, k], dt, h,
                       trip_time_s=k * dt, cabin0_c=cabin0)
        if controller is None:
            c = BEVControls(gear=ctrl["gear"][:, k].astype(np.int64), regen_fraction=ones)
        else:
            c = controller(p, state, d)
        res, state = bev_step(p, state, d, c)
        gears.append(np.asarray(res.gear))
        for name in names:
            rows[name].append(getattr(res, name))
    out = {k: np.stack(v, axis=1).astype(float) for k, v in rows.items()}
    return out, {"gear": np.stack(gears, axis=1).astype(np.int64)}


def _volt_run(p, speed, grade, amb, dt, init, ctrl, names):
    from evgym.vehicles.volt import VoltControls, volt_step
    from evgym.vehicles.volt import initial_state as volt_initial_state

    b, n = grade.shape
    amb0 = init["_amb0"]
    mode0 = _pick(init, "mode", ctrl["mode"][:, 0] if ctrl else 0.0)
    state = volt_initial_state(
        p, b, soc=init["soc"], temp_c=_pick(init, "batt_temp_c", amb0),
        coolant_c=_pick(init, "coolant_c", amb0), catalyst_c=_pick(init, "catalyst_c", amb0),
        mode=np.asarray(mode0).astype(np.int64))
    controller = volt_supervisor if ctrl is None else None
    rows = {k: [] for k in names}
    modes, powers = [], []
    ones = np.ones(b)
    for k in range(n):
        d = StepDemand(speed[:, k], speed[:, k + 1], grade[:, k], amb[:, k], dt)
        if controller is None:
            c = VoltControls(mode=ctrl["mode"][:, k].astype(np.int64),
                             engine_power_w=ctrl["eng_power_w"][:, k], regen_fraction=ones)
        else:
            c = controller(p, state, d)
        res, state = volt_step(p, state, d, c)
        modes.append(np.asarray(res.mode))
        powers.append(np.asarray(c.engine_power_w, dtype=float) * ones)
        extra = {"fuel_rate_gps": res.fuel_g / dt, "eng_speed_radps": res.engine_speed_radps,
                 "eng_torque_nm": res.engine_torque_nm}
        for name in names:
            rows[name].append(extra[name] if name in extra else getattr(res, name))
    out = {k: np.stack(v, axis=1).astype(float) for k, v in rows.items()}
    return out, {"mode": np.stack(modes, axis=1).astype(np.int64),
                 "eng_power_w": np.stack(powers, axis=1)}
