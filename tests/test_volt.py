"""Volt Gen II PHEV at vehicle level: energy audit, CD/CS behaviour, fuel penalties,
auxiliary-pump switch spike, infeasible requests, random-control invariants and the
SOC correction (``evgym.simulate.simulate_volt`` with the rule-based supervisor).
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evgym import calibration
from evgym.controllers.volt import volt_supervisor
from evgym.cycles import load_cycle
from evgym.physics.aux_pump import aux_pump_power_w
from evgym.physics.engine_thermal import cranking_fuel_g
from evgym.simulate import (
    ENGINE_TO_BATTERY_EFFICIENCY,
    SimResult,
    VoltSimResult,
    simulate,
    simulate_bev,
    simulate_volt,
    soc_corrected_fuel_g,
    soc_fuel_equivalent_g,
)
from evgym.vehicles import load_vehicle
from evgym.vehicles.bev import StepDemand
from evgym.vehicles.volt import (
    EV1,
    EV2,
    FER,
    HER,
    LER,
    MODE_NAMES,
    VOLT_AUDIT_SINKS,
    VOLT_AUDIT_SOURCES,
    VoltControls,
    initial_state,
    volt_step,
    warm_state,
)

AUDIT_TOLERANCE = 0.005  # relative to fuel energy + energy released by the cells
STEP_IDENTITY_RTOL = 1e-6
CYCLES = ("udds", "hwfet", "us06", "wltc3b")
CS_SOC_TOLERANCE = 0.01  # absolute SOC at the end of a charge-sustaining run
PENALTY_FLAGS = {"catalyst": "catalyst_heating_enabled", "cold_start": "cold_start_enabled",
                 "cranking": "cranking_enabled", "transient": "transient_enabled"}
PENALTY_FIELDS = {"catalyst": "pen_catalyst_g", "cold_start": "pen_cold_start_g",
                  "cranking": "pen_cranking_g", "transient": "pen_transient_g"}
THERMAL = ("catalyst", "cold_start", "cranking")
# UDDS phase 1 (the "cold transient" phase of the FTP): every penalty occurs in it.
UDDS_PHASE1_S = 505.0


@cache
def volt():
    return load_vehicle("volt")


def params_with(off: tuple[str, ...] = ()):
    p = volt()
    if not off:
        return p
    pen = dataclasses.replace(p.penalties, **{PENALTY_FLAGS[k]: False for k in off})
    return dataclasses.replace(p, penalties=pen)


@cache
def cycle(name: str, end_s: float | None = None):
    c = load_cycle(name)
    return c if end_s is None else c.segment(0.0, end_s)


@cache
def run(name: str, mode: str = "cs", cold: bool = True, off: tuple[str, ...] = (),
        end_s: float | None = None) -> VoltSimResult:
    return simulate_volt(params_with(off), cycle(name, end_s), mode=mode, cold_start=cold)


def demand(v0, v1, grade=0.0, ambient_c=22.0, dt_s=1.0):
    def a(x):
        return np.atleast_1d(np.asarray(x, dtype=float))

    return StepDemand(a(v0), a(v1), a(grade), a(ambient_c), dt_s)


def controls(mode, power_w=0.0, regen=1.0):
    return VoltControls(np.atleast_1d(np.asarray(mode, dtype=np.int64)),
                        np.atleast_1d(np.asarray(power_w, dtype=float)),
                        np.atleast_1d(np.asarray(regen, dtype=float)))


def assert_all_finite(result):
    for name, value in result._asdict().items():
        assert np.all(np.isfinite(np.asarray(value, dtype=float))), name


def step_residual(result) -> tuple[np.ndarray, np.ndarray]:
    terms = [np.asarray(getattr(result, k), dtype=float) for k in VOLT_AUDIT_SOURCES]
    sinks = [np.asarray(getattr(result, k), dtype=float) for k in VOLT_AUDIT_SINKS]
    scale = sum(np.abs(t) for t in terms + sinks)
    return sum(terms) - sum(sinks), scale


# --------------------------------------------------------------------------- energy audit


AUDIT_CASES = [pytest.param(c, m, id=f"{c}-{m}") for c in CYCLES for m in ("cd", "cs")]


@pytest.mark.parametrize(("name", "mode"), AUDIT_CASES)
def test_audit_closes(name, mode):
    sim = run(name, mode)
    err = sim.audit_error()
    assert err.shape == (1,) and np.all(np.isfinite(err))
    assert abs(float(err[0])) < AUDIT_TOLERANCE
    s = sim.summary()
    assert abs(s["energy_audit_error"]) < AUDIT_TOLERANCE
    # and step by step
    resid = sim.step_residual_w()
    scale = sum(np.abs(sim.trace[k]) for k in sim.audit_sources + sim.audit_sinks)
    assert np.all(np.abs(resid) <= STEP_IDENTITY_RTOL * (scale + 1.0))
    # the breakdown's sinks add up to its sources
    bd = s["breakdown"]
    sources = bd["fuel_energy"] + bd["cells_net"] + bd["unmet"]
    sinks = sum(bd[k] for k in ("engine_loss", "mga_loss", "mgb_loss", "inverter_loss",
                                "final_drive_loss", "drive_unit_inertia_net",
                                "drive_unit_sync_net", "aux_pump",
                                "accessories", "hvac", "battery_loss", "road_rolling",
                                "road_aero", "grade_net", "kinetic_net", "friction_braking"))
    assert sinks == pytest.approx(sources, rel=AUDIT_TOLERANCE)
    # net cell energy = terminal energy + internal loss; fuel energy = grams x LHV
    assert bd["cells_net"] == pytest.approx(bd["battery_terminal_net"] + bd["battery_loss"],
                                            rel=1e-9, abs=1e-9)
    lhv = volt().engine.fuel_lhv_j_per_kg
    assert bd["fuel_energy"] == pytest.approx(s["fuel_g"] * 1e-3 * lhv / 3600.0, rel=1e-12,
                                              abs=1e-12)


def test_audit_uses_the_volt_lists_and_detects_a_missing_sink():
    sim = run("udds", "cs")
    assert sim.audit_sources == VOLT_AUDIT_SOURCES and sim.audit_sinks == VOLT_AUDIT_SINKS
    trace = dict(sim.trace)
    trace["engine_loss_w"] = np.zeros_like(trace["engine_loss_w"])
    broken = dataclasses.replace(sim, trace=trace)
    assert abs(float(broken.audit_error()[0])) > 10 * AUDIT_TOLERANCE
    # the BEV result keeps its own lists
    assert "fuel_power_w" not in SimResult.__dataclass_fields__["audit_sources"].default


# --------------------------------------------------------------------------- CD and CS


@pytest.mark.parametrize("name", ["udds", "hwfet"])
def test_cd_from_full_uses_no_fuel_and_only_ev_modes(name):
    sim = run(name, "cd")
    s = sim.summary()
    assert s["initial_soc"] == 0.9
    assert s["fuel_g"] == 0.0 and s["fuel_mj"] == 0.0
    assert s["engine_starts"] == 0
    assert set(np.unique(sim.trace["mode"])) <= {EV1, EV2}
    assert s["mode_time_s"]["LER"] == s["mode_time_s"]["FER"] == s["mode_time_s"]["HER"] == 0
    assert sum(s["mode_time_s"].values()) == pytest.approx(s["duration_s"])
    assert all(v == 0.0 for v in s["penalties_g"].values())
    assert s["catalyst_lightoff_s"] is None
    assert s["final_soc"] < 0.9 and s["battery_energy_wh"] > 0.0


@pytest.mark.parametrize("name", ["udds", "hwfet"])
def test_cs_ends_near_target(name):
    s = run(name, "cs").summary()
    target = volt().charge_sustaining.target_soc
    assert s["initial_soc"] == target == s["target_soc"]
    assert abs(s["final_soc"] - target) < CS_SOC_TOLERANCE
    assert s["fuel_g"] > 0.0 and s["engine_starts"] >= 1


@pytest.mark.parametrize("cold", [True, False], ids=["cold", "warm"])
@pytest.mark.parametrize("name", CYCLES)
def test_cs_ends_within_the_j1711_window(name, cold):
    """Issue 24: the supervisor sustains charge on every bundled cycle, warm and cold:
    |net battery energy change| / fuel energy within SAE J1711's 1 %."""
    s = run(name, "cs", cold=cold).summary()
    corr = s["soc_correction"]
    assert abs(corr["net_energy_change_ratio"]) <= 0.01, corr
    assert corr["within_j1711_tolerance"]


def test_transient_map_sum_matches_the_mvem_along_a_udds_run():
    """Issue 24 item 1: the grams the step charges from the ramp-built penalty map over
    a cold UDDS run agree within 20 % with the excess fuel of the mean-value engine
    model run continuously along the same engine trajectory (every running stretch,
    from steady state at its first sample; benchmarks/transient_check.py at the
    engine's 2 ms step gives map 4.65 g against MVEM 4.21 g). 5 ms here: the UDDS
    excess moves 0.5 % against 2 ms."""
    c = calibration.transient_map_check(volt(), run("udds", "cs", cold=True), step_s=0.005)
    assert len(c["stretches"]) >= 5
    mvem, mapped = c["mvem_excess_g"], c["map_sum_g"]
    assert mvem > 0.5
    assert mapped == pytest.approx(mvem, rel=0.20)


def test_catalyst_heating_after_a_cold_start():
    """Issue 24: from the first start to light-off the engine runs at the ECU's
    catalyst-heating speed floor (in the speed-free modes) and at the supervisor's
    low catalyst-heating load; without the floor it runs slower at that load."""
    from evgym.controllers.volt import VoltSupervisorParams

    p, s = volt(), VoltSupervisorParams()
    t = run("udds", "cs", cold=True).trace
    k0 = int(np.argmax(t["engine_started"][:, 0]))
    k_lit = int(np.argmax(t["catalyst_c"][:, 0] >= p.penalties.catalyst_light_off_c))
    assert k_lit > k0 + 5
    heat = slice(k0, k_lit)
    on = t["engine_on"][heat, 0].astype(bool)
    free = on & np.isin(t["mode"][heat, 0], (LER, HER))
    assert free.sum() >= 5
    floor = p.penalties.catalyst_heating_speed_radps
    assert np.all(t["engine_speed_radps"][heat, 0][free] >= floor - 1e-6)
    assert np.all(t["engine_power_w"][heat, 0][on] <= s.catalyst_heating_power_w + 1e-6)
    # the same requests without the floor: the optimal line is slower at these loads
    from evgym.vehicles.volt import engine_request

    w_ax = np.full(free.sum(), 5.0)
    power = t["engine_power_w"][heat, 0][free]
    w_cold, t_cold = engine_request(p, np.full(free.sum(), LER), w_ax, power,
                                    catalyst_c=np.full(free.sum(), 50.0))
    w_lit, _ = engine_request(p, np.full(free.sum(), LER), w_ax, power)
    assert np.all(w_cold >= floor - 1e-6) and np.all(w_lit < floor)
    np.testing.assert_allclose(w_cold * t_cold, power, rtol=1e-9)


@pytest.mark.parametrize("ambient_c", [-7.0, 35.0])
def test_cs_sustains_with_the_hvac_load(ambient_c):
    """The supervisor's engine request covers the heater / AC load too. At -7 degC
    the heater draws 4.25 kW; while the request counted only the 12 V accessories,
    the rule-based agent in the env (engine power on the env's 7.5 kW levels)
    emptied the battery within 300 s of a cold UDDS."""
    from evgym.agents import harness

    p = volt()
    row = harness.evaluate("volt", ["rule-based"], [cycle("udds", 600.0)], warm=False,
                           ambient_c=ambient_c)[0]
    assert row["completed"]
    assert abs(row["final_soc"] - p.charge_sustaining.target_soc) < 2 * CS_SOC_TOLERANCE
    assert row["final_soc"] > p.battery.soc_min + 0.005


@pytest.mark.parametrize("name", CYCLES)
def test_cs_reports_soc_corrected_fuel(name):
    """On every cycle (US06 ends well above the target with this supervisor) the
    summary carries the SOC-corrected fuel and says how it was computed."""
    s = run(name, "cs").summary()
    p = volt()
    corr = s["soc_correction"]
    assert "J1711" in corr["method"]
    assert corr["engine_to_battery_efficiency"] == ENGINE_TO_BATTERY_EFFICIENCY
    delta = s["initial_soc"] - s["final_soc"]
    expected = s["fuel_g"] + delta * p.battery.nominal_energy_wh * 3600.0 / (
        p.engine.fuel_lhv_j_per_kg * ENGINE_TO_BATTERY_EFFICIENCY) * 1e3
    assert s["soc_corrected_fuel_g"] == pytest.approx(expected, rel=1e-12)
    assert np.sign(s["soc_corrected_fuel_g"] - s["fuel_g"]) == np.sign(delta)
    nec = corr["net_energy_change_ratio"]
    assert nec == pytest.approx(corr["battery_energy_delta_wh"] * 3600.0 / (s["fuel_mj"] * 1e6))
    assert corr["within_j1711_tolerance"] == (abs(nec) <= 0.01)


# --------------------------------------------------------------------------- penalties


def test_cold_start_has_catalyst_and_cold_start_penalties():
    s = run("udds", "cs", cold=True).summary()
    assert s["penalties_g"]["catalyst"] > 0.0
    assert s["penalties_g"]["cold_start"] > 0.0
    assert s["penalties_g"]["cranking"] > 0.0
    assert s["fuel_g"] > run("udds", "cs", cold=False).summary()["fuel_g"]


def test_warm_start_has_no_thermal_penalties_while_warm():
    """Warm engine, UDDS phase 1 (the catalyst stays hot between the starts): no
    catalyst-heating and no cold-start fuel."""
    s = run("udds", "cs", cold=False, end_s=UDDS_PHASE1_S).summary()
    assert s["engine_starts"] >= 1
    assert s["penalties_g"]["catalyst"] == 0.0
    assert s["penalties_g"]["cold_start"] == 0.0
    assert s["catalyst_lightoff_after_start_s"] == 0.0  # lit when the engine first starts


def test_warm_start_catalyst_heating_only_after_it_cooled_in_ev():
    """Full UDDS from warm: the coolant never falls below the cold-start threshold, but
    the catalyst cools below light-off during the long EV stretch of phase 2, and the
    heating penalty then applies, only on steps that start below light-off."""
    p = volt()
    sim = run("udds", "cs", cold=False)
    t = sim.trace
    assert sim.summary()["penalties_g"]["cold_start"] == 0.0
    cat_before = np.concatenate([sim.initial_catalyst_c, t["catalyst_c"][:-1, 0]])
    heating = t["pen_catalyst_g"][:, 0] > 0.0
    assert np.all(cat_before[heating] < p.penalties.catalyst_light_off_c)
    assert np.all(t["engine_on"][heating, 0])
    first_start = int(np.argmax(t["engine_started"][:, 0]))
    assert not heating[first_start]
    cold = run("udds", "cs", cold=True).summary()["penalties_g"]["catalyst"]
    assert t["pen_catalyst_g"].sum() < 0.5 * cold


def test_cranking_grams_equal_starts_times_per_start_value():
    p = volt()
    for sim in (run("udds", "cs", cold=True), run("us06", "cs", cold=True)):
        t = sim.trace
        started = t["engine_started"][:, 0]
        cool_before = np.concatenate([sim.initial_coolant_c, t["coolant_c"][:-1, 0]])
        w_start = np.maximum(t["engine_speed_radps"][:, 0], 1.0)
        per_start = cranking_fuel_g(p.penalties, cool_before, w_start)
        expected = np.where(started, per_start, 0.0)
        np.testing.assert_allclose(t["pen_cranking_g"][:, 0], expected, rtol=0, atol=1e-9)
        s = sim.summary()
        assert s["penalties_g"]["cranking"] == pytest.approx(expected.sum(), abs=1e-9)
        assert int((t["pen_cranking_g"][:, 0] > 0).sum()) == s["engine_starts"] > 0


@pytest.mark.parametrize("term", list(PENALTY_FLAGS))
def test_switching_a_penalty_off_zeroes_that_term(term):
    base = run("udds", "cs", cold=True, end_s=UDDS_PHASE1_S)
    off = run("udds", "cs", cold=True, off=(term,), end_s=UDDS_PHASE1_S)
    sb, so = base.summary(), off.summary()
    assert sb["penalties_g"][term] > 0.0
    assert np.all(off.trace[PENALTY_FIELDS[term]] == 0.0)
    assert so["penalties_g"][term] == 0.0
    for other in PENALTY_FLAGS:
        if other != term:
            assert so["penalties_g"][other] > 0.0, other
    assert so["fuel_g"] < sb["fuel_g"]


def _penalty_state(p, *, running: bool):
    """Cold engine (coolant and catalyst at 22 degC); running in LER at 1500 rpm / 40 N*m
    if ``running``, else off in EV1."""
    s = initial_state(p, 1, soc=0.5, temp_c=22.0)
    if not running:
        return s
    return s._replace(mode=np.array([LER]), engine_on=np.array([True]),
                      engine_speed_radps=np.array([157.08]), engine_torque_nm=np.array([40.0]),
                      time_since_switch_s=np.array([5.0]))


@pytest.mark.parametrize("term", list(PENALTY_FLAGS))
def test_penalty_flag_changes_only_its_term_in_a_step(term):
    """Same state and controls: with the flag off, exactly that term is 0, the other
    terms are unchanged and the fuel drops by exactly that term."""
    running = term != "cranking"  # cranking needs a start, transient a running engine
    d = demand(10.0, 11.0)
    c = controls(LER, 25e3)
    on, _ = volt_step(volt(), _penalty_state(volt(), running=running), d, c)
    p_off = params_with((term,))
    off, _ = volt_step(p_off, _penalty_state(p_off, running=running), d, c)
    assert float(getattr(on, PENALTY_FIELDS[term])[0]) > 0.0
    assert float(getattr(off, PENALTY_FIELDS[term])[0]) == 0.0
    for other, name in PENALTY_FIELDS.items():
        if other != term:
            assert getattr(off, name)[0] == getattr(on, name)[0], other
    assert on.fuel_g[0] - off.fuel_g[0] == pytest.approx(
        float(getattr(on, PENALTY_FIELDS[term])[0]), rel=1e-12)
    assert on.fuel_base_gps[0] == off.fuel_base_gps[0]


def test_catalyst_lightoff_time():
    p = volt()
    sim = run("udds", "cs", cold=True)
    s = sim.summary()
    t = sim.trace
    k0 = int(np.argmax(t["engine_started"][:, 0]))
    t_light = s["catalyst_lightoff_s"]
    assert t_light is not None and t_light > sim.step_time_s[k0]
    assert s["catalyst_lightoff_after_start_s"] == pytest.approx(t_light - sim.step_time_s[k0])
    k_light = int(round(t_light - sim.dt_s))  # step whose end is t_light (1 s steps)
    lo = p.penalties.catalyst_light_off_c
    assert t["catalyst_c"][k_light, 0] >= lo
    assert np.all(t["catalyst_c"][k0:k_light, 0] < lo)


# --------------------------------------------------------------------------- aux pump


@pytest.mark.parametrize(("prev", "new"), [(EV1, EV2), (EV1, LER), (LER, HER)])
def test_pump_switch_spike_in_the_switch_step(prev, new):
    p = volt()
    s0 = warm_state(p, 1, soc=0.5)
    on = np.array([prev >= LER])
    switching = s0._replace(mode=np.array([prev]), engine_on=on)
    staying = s0._replace(mode=np.array([new]), engine_on=np.array([new >= LER]))
    if new >= LER and prev < LER:  # same engine state in both: only the switch differs
        staying = staying._replace(engine_on=np.array([False]))
    d = demand(15.0, 15.5)
    c = controls(new, 15e3)
    r_sw, _ = volt_step(p, switching, d, c)
    r_st, _ = volt_step(p, staying, d, c)
    assert bool(r_sw.switched[0]) and not bool(r_st.switched[0])
    ap = p.aux_pump
    dt = d.dt_s
    spike_shaft = ap.switch_spike_w * ap.switch_spike_tau_s * (
        1.0 - np.exp(-min(dt, ap.switch_spike_duration_s) / ap.switch_spike_tau_s)) / dt
    assert r_sw.aux_pump_w[0] - r_st.aux_pump_w[0] == pytest.approx(
        spike_shaft / ap.efficiency, rel=1e-9)
    # the pump load sits on the bus: the battery supplies the difference (no clipping here)
    assert r_sw.batt_power_w[0] > r_st.batt_power_w[0]


def test_pump_spike_energy_over_a_run():
    """Over a run, the pump energy above its no-switch value is the spike energy of
    every switch, each spike cut short by the next switch or the end of the cycle."""
    p = volt()
    ap = p.aux_pump
    sim = run("udds", "cs")
    t = sim.trace
    v = 0.5 * (sim.cycle.speed_mps[:-1] + sim.cycle.speed_mps[1:])
    w_ax = v / p.drive_unit.wheel_radius_m
    t_axle = np.where(w_ax > 1e-6, t["axle_power_w"][:, 0] / np.maximum(w_ax, 1e-6), 0.0)
    no_spike = aux_pump_power_w(ap, t["mode"][:, 0], t_axle, v, np.inf, sim.dt_s)
    extra_j = float((t["aux_pump_w"][:, 0] - no_spike).sum() * sim.dt_s)
    k_sw = np.nonzero(t["switched"][:, 0])[0]
    assert k_sw.size > 0
    t_sw = sim.step_time_s[k_sw]
    until = np.append(t_sw[1:], sim.cycle.duration_s) - t_sw
    span = np.minimum(until, ap.switch_spike_duration_s)
    expected_j = float(np.sum(ap.switch_spike_w * ap.switch_spike_tau_s
                              * (1.0 - np.exp(-span / ap.switch_spike_tau_s))) / ap.efficiency)
    assert extra_j == pytest.approx(expected_j, rel=1e-9)
    assert extra_j <= k_sw.size * ap.switch_energy_j * (1 + 1e-9)


# --------------------------------------------------------------------------- infeasible


@pytest.mark.parametrize(("name", "mode", "power_w", "v0", "v1"), [
    ("FER at 5 m/s", FER, 20e3, 5.0, 5.0),      # fixed engine speed below idle
    ("EV1 0 -> 40 m/s in 1 s", EV1, 0.0, 0.0, 40.0),
    ("HER 0 -> 40 m/s in 1 s", HER, 75e3, 0.0, 40.0),
    ("EV2 0 -> 30 m/s in 1 s", EV2, 0.0, 0.0, 30.0),
])
def test_infeasible_request_is_clipped_and_reported(name, mode, power_w, v0, v1):
    p = volt()
    r, nxt = volt_step(p, warm_state(p, 1, soc=0.5), demand(v0, v1), controls(mode, power_w))
    assert_all_finite(r)
    assert bool(r.limit_hit[0]) or r.unmet_wheel_w[0] > 0.0
    assert r.unmet_wheel_w[0] >= -1e-6
    resid, scale = step_residual(r)
    assert abs(resid[0]) <= STEP_IDENTITY_RTOL * (scale[0] + 1.0)
    for a in (nxt.engine_speed_radps, nxt.coolant_c, nxt.catalyst_c, nxt.battery.soc):
        assert np.all(np.isfinite(a))
    if v1 - v0 > 20.0:
        assert r.unmet_wheel_w[0] > 0.0  # 1 g+ launches are beyond the powertrain


def test_fer_outside_the_engine_running_window_stalls():
    """FER ties the engine to the wheels: below 1000 rpm (standstill, 5 m/s) it cannot
    run there. It stalls: off, no fuel, no torque, flagged; the next ER step is a start
    with its cranking grams. Inside the window (25 m/s) FER runs the engine."""
    p = volt()
    du = p.drive_unit
    ratio_speed = du.fer_engine_ratio / du.wheel_radius_m  # engine rad/s per m/s
    assert 5.0 * ratio_speed < du.engine_min_speed_radps < 25.0 * ratio_speed
    state = warm_state(p, 1, soc=0.5)
    _, state = volt_step(p, state, demand(5.0, 5.0), controls(LER, 20e3))
    assert state.engine_on[0]  # running in LER before
    for v in (5.0, 0.0):
        r, state = volt_step(p, state, demand(v, v), controls(FER, 20e3))
        assert r.mode[0] == FER and not r.engine_on[0] and r.limit_hit[0]
        assert r.fuel_g[0] == 0.0 and r.engine_torque_nm[0] == 0.0
        assert not state.engine_on[0]
    r, state = volt_step(p, state, demand(25.0, 25.0), controls(FER, 20e3))
    assert r.engine_on[0] and r.engine_started[0] and r.fuel_g[0] > 0.0
    assert r.pen_cranking_g[0] > 0.0
    resid, scale = step_residual(r)
    assert abs(resid[0]) <= STEP_IDENTITY_RTOL * (scale[0] + 1.0)


@pytest.mark.parametrize("loop", [
    pytest.param([(HER, 10e3), (FER, 25e3)] * 4 + [(HER, 10e3)], id="her-fer-her"),
    pytest.param([(EV1, 0.0), (HER, 30e3), (HER, 10e3), (EV1, 0.0)] * 2, id="ev1-her-ev1"),
    pytest.param([(EV2, 0.0), (LER, 20e3), (FER, 20e3), (EV1, 0.0)], id="ev2-ler-fer-ev1"),
])
def test_rotating_energy_over_a_closed_loop_of_switches_is_zero(loop):
    """At constant speed, a loop of mode switches that ends where it started (mode,
    engine speed) leaves the drive unit's rotating energy as it was: the inertia
    torques plus the clutch-sync exchange book zero net, and every step books the
    change of ``rotating_energy_j``. The inertia torques alone do not (a mode switch
    moves the node speeds outside them): a DP once drew free energy from HER <-> FER
    switching that way."""
    p = volt()
    v = 25.0
    state = warm_state(p, 1, soc=0.5)
    first_mode, first_power = loop[-1]
    _, state = volt_step(p, state, demand(v, v), controls(first_mode, first_power))
    start_speed = state.engine_speed_radps.copy()
    booked = inertia_only = 0.0
    for mode, power in loop:
        r, state = volt_step(p, state, demand(v, v), controls(mode, power))
        booked += float(r.inertia_power_w[0] + r.rotor_sync_w[0])
        inertia_only += float(r.inertia_power_w[0])
        resid, scale = step_residual(r)
        assert abs(resid[0]) <= STEP_IDENTITY_RTOL * (scale[0] + 1.0)
    assert state.mode[0] == first_mode
    np.testing.assert_allclose(state.engine_speed_radps, start_speed, rtol=1e-9, atol=1e-9)
    assert abs(booked) < 1e-6
    assert abs(inertia_only) > 500.0  # J over 1 s steps: what the torques alone miss


def test_rotating_energy_of_fer_by_hand():
    """FER: MGA held by C1 + C2, the engine at the fixed ratio to the axle, MGB and the
    carrier at their axle ratios: 1/2 sum I w^2 of the moving parts."""
    from evgym.physics.planetary import rotating_energy_j, speeds

    p = volt()
    du = p.drive_unit
    w_ax = 60.0
    s = speeds(du, FER, w_ax)
    assert s.mga_radps == pytest.approx(0.0, abs=1e-12)
    assert s.engine_radps == pytest.approx(du.fer_engine_ratio * w_ax)
    hand = 0.5 * (du.engine_inertia_kgm2 * (du.fer_engine_ratio * w_ax) ** 2
                  + p.mgb.rotor_inertia_kgm2 * float(s.mgb_radps) ** 2
                  + du.carrier_inertia_kgm2 * (du.final_drive_ratio * w_ax) ** 2)
    assert float(rotating_energy_j(du, p.mga, p.mgb, FER, w_ax)) == pytest.approx(hand,
                                                                                rel=1e-12)


# --------------------------------------------------------------------------- invariants


@st.composite
def episodes(draw):
    n = draw(st.integers(2, 12))
    speeds = draw(st.lists(st.floats(0.0, 40.0, allow_nan=False), min_size=n + 1,
                           max_size=n + 1))
    modes = draw(st.lists(st.integers(0, 4), min_size=n, max_size=n))
    power = draw(st.lists(st.floats(0.0, 80e3, allow_nan=False), min_size=n, max_size=n))
    regen = draw(st.lists(st.floats(0.0, 1.0, allow_nan=False), min_size=n, max_size=n))
    grade = draw(st.floats(-0.08, 0.08, allow_nan=False))
    soc = draw(st.floats(0.05, 0.95, allow_nan=False))
    ambient = draw(st.floats(-20.0, 40.0, allow_nan=False))
    warm = draw(st.booleans())
    return speeds, modes, power, regen, grade, soc, ambient, warm


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(episodes())
def test_random_controls_keep_invariants(ep):
    speeds, modes, power, regen, grade, soc, ambient, warm = ep
    p = volt()
    state = (warm_state(p, 1, soc=soc, temp_c=ambient) if warm
             else initial_state(p, 1, soc=soc, temp_c=ambient))
    for k, (m, pw, rg) in enumerate(zip(modes, power, regen, strict=True)):
        r, state = volt_step(p, state, demand(speeds[k], speeds[k + 1], grade, ambient),
                             controls(m, pw, rg))
        assert_all_finite(r)
        assert 0.0 <= r.soc[0] <= 1.0
        assert r.fuel_g[0] >= 0.0 and r.aux_pump_w[0] >= 0.0
        resid, scale = step_residual(r)
        assert abs(resid[0]) <= STEP_IDENTITY_RTOL * (scale[0] + 1.0), (k, resid, scale)
        for a in (*state.battery, state.engine_speed_radps, state.engine_torque_nm,
                  state.coolant_c, state.catalyst_c, state.time_since_switch_s):
            assert np.all(np.isfinite(a))


# --------------------------------------------------------------------------- SOC correction


def test_soc_correction_hand_calculation():
    # 1 % SOC of an 18 kWh pack = 180 Wh = 648 kJ; at 42.6 MJ/kg and 30 % engine-to-battery
    # efficiency: 648e3 / (42.6e6 x 0.30) kg = 50.704 g
    g = soc_fuel_equivalent_g(0.01, 18000.0, 42.6e6, 0.30)
    assert g == pytest.approx(648e3 / 12.78e6 * 1e3, rel=1e-12)
    assert g == pytest.approx(50.7042, abs=1e-4)
    assert soc_corrected_fuel_g(300.0, 0.17, 0.16, 18000.0, 42.6e6, 0.30) == pytest.approx(
        350.7042, abs=1e-4)
    # charged battery: credit
    assert soc_corrected_fuel_g(300.0, 0.16, 0.17, 18000.0, 42.6e6, 0.30) == pytest.approx(
        249.2958, abs=1e-4)
    # the named constant is the product of the stated efficiencies
    assert ENGINE_TO_BATTERY_EFFICIENCY == pytest.approx(0.35 * 0.90 * 0.95, abs=0.002)
    with pytest.raises(ValueError, match="efficiency"):
        soc_fuel_equivalent_g(0.01, 18000.0, 42.6e6, 0.0)


# --------------------------------------------------------------------------- API


def test_simulate_dispatches_and_validates():
    c = cycle("udds", 120.0)
    sim = simulate(volt(), c)
    assert isinstance(sim, VoltSimResult)
    assert sim.summary()["mode"] == "cs" and sim.summary()["cold_start"] is True
    assert sim.initial_soc[0] == volt().charge_sustaining.target_soc
    cd = simulate(volt(), c, mode="cd")
    assert cd.initial_soc[0] == 0.9
    bolt = load_vehicle("bolt")
    from evgym.controllers.bev import max_regen

    a = simulate(bolt, c).summary()
    b = simulate_bev(bolt, c, max_regen).summary()
    assert a == b
    with pytest.raises(ValueError, match="mode must be one of"):
        simulate_volt(volt(), c, mode="blended")
    with pytest.raises(ValueError, match="init_soc"):
        simulate_volt(volt(), c, init_soc=1.5)
    with pytest.raises(TypeError, match="VoltParams"):
        simulate_volt(bolt, c)
    with pytest.raises(TypeError, match="no simulator"):
        simulate(object(), c)


def test_batched_run_matches_single():
    c = cycle("udds", 300.0)
    one = simulate_volt(volt(), c, volt_supervisor)
    many = simulate_volt(volt(), c, volt_supervisor, batch=3)
    np.testing.assert_allclose(many.fuel_g(), one.fuel_g()[0], rtol=1e-12)
    np.testing.assert_allclose(many.trace["soc"][-1], one.trace["soc"][-1, 0], rtol=1e-12)
    assert many.summary(2)["mode_switches"] == one.summary()["mode_switches"]


def test_summary_fields():
    s = run("udds", "cs").summary()
    for key in ("fuel_g", "fuel_mj", "mode_time_s", "mode_switches", "engine_starts",
                "penalties_g", "catalyst_lightoff_s", "soc_corrected_fuel_g", "soc_correction",
                "battery_energy_wh", "wh_per_km", "initial_soc", "final_soc",
                "energy_audit_error", "breakdown"):
        assert key in s, key
    assert list(s["mode_time_s"]) == list(MODE_NAMES)
    assert set(s["penalties_g"]) == {"catalyst", "cold_start", "cranking", "transient"}
    assert sum(s["mode_time_s"].values()) == pytest.approx(s["duration_s"])
    assert s["fuel_mj"] == pytest.approx(s["fuel_g"] * 1e-3 * volt().engine.fuel_lhv_j_per_kg
                                         / 1e6)
    assert sum(s["penalties_g"].values()) == pytest.approx(
        sum(run("udds", "cs").trace[k].sum() for k in PENALTY_FIELDS.values()))


# --------------------------------------------------------------------------- recorded


def test_record_udds_cs_cold_fuel(record_property):
    """Recorded, not asserted against the paper: UDDS CS, cold start, 22 degC, with every
    penalty on and with the thermal ones (catalyst heating, cold start, cranking) off.
    volt_gen2_energy_thesis: 405 g measured, 401 g / 367 g modelled with / without."""
    on = run("udds", "cs", cold=True).summary()
    off = run("udds", "cs", cold=True, off=THERMAL).summary()
    for label, s in (("penalties_on", on), ("thermal_penalties_off", off)):
        record_property(f"udds_cs_cold_{label}_fuel_g", round(s["fuel_g"], 2))
        record_property(f"udds_cs_cold_{label}_soc_corrected_fuel_g",
                        round(s["soc_corrected_fuel_g"], 2))
    print(f"UDDS CS cold 22 degC: {on['fuel_g']:.1f} g with penalties "
          f"({on['soc_corrected_fuel_g']:.1f} g SOC-corrected), {off['fuel_g']:.1f} g "
          f"without the thermal ones ({off['soc_corrected_fuel_g']:.1f} g)")
    assert all(off["penalties_g"][k] == 0.0 for k in THERMAL)
    assert on["fuel_g"] > off["fuel_g"] > 0.0


def test_udds_cs_cold_fuel_matches_the_thesis_measurement():
    """Issues 3 and 24: UDDS charge sustaining from a cold start at the thesis test's
    conditions (ANL 61607029: 29 degC test cell, no climate control; see
    evgym.calibration) with the rule-based supervisor burns 405 g +/- 5 %, ending
    within 1 % SOC of the target (so the raw fuel is the figure, not only the
    SOC-corrected one)."""
    s = calibration.thesis_test_run(volt())
    p = volt()
    assert abs(s["final_soc"] - p.charge_sustaining.target_soc) <= 0.01
    assert s["fuel_g"] == pytest.approx(calibration.THESIS_MEASURED_G, rel=0.05)
    assert s["soc_corrected_fuel_g"] == pytest.approx(calibration.THESIS_MEASURED_G, rel=0.05)


def test_thermal_penalties_match_the_thesis_decomposition():
    """Issue 24 item 5: the thermal penalties' magnitudes in volt_gen2.yaml are the
    calibration of evgym.calibration (one common scale on the four magnitudes), so
    that on the thesis's test they cost the share of the run the thesis's model
    gives them, 1 - 367 / 401. A physics change that moves the share by more than
    0.3 points needs the calibration re-run
    (benchmarks/volt_thermal_calibration.py)."""
    share, on, off = calibration.thermal_share(volt())
    assert share == pytest.approx(calibration.THESIS_THERMAL_SHARE, abs=0.003)
    assert all(off["penalties_g"][k] == 0.0 for k in THERMAL)
    assert all(on["penalties_g"][k] > 0.0 for k in THERMAL)


def test_thermal_penalties_off_lower_udds_fuel_by_6_to_12_percent():
    """At 22 degC with the HVAC model on (the package's default run) the calibrated
    penalties still cost 6-12 % of a cold UDDS."""
    on = run("udds", "cs", cold=True).summary()
    off = run("udds", "cs", cold=True, off=THERMAL).summary()
    assert 0.06 <= 1.0 - off["fuel_g"] / on["fuel_g"] <= 0.12


def test_engine_surplus_is_limited_not_lost():
    """Engine power that neither the wheels nor the battery can take (a large request
    at light load, beyond the charge limit or what the machines absorb) is not burnt
    for nothing: the request is lowered and the step solved again."""
    from evgym.vehicles.bev import StepDemand
    from evgym.vehicles.volt import VoltControls, engine_surplus_w, volt_step, warm_state

    rng = np.random.default_rng(3)
    n = 600
    st = warm_state(volt(), n, soc=rng.uniform(0.155, 0.2, n))
    st = st._replace(mode=rng.integers(0, 5, n), engine_on=rng.random(n) < 0.5)
    v0 = rng.uniform(0.0, 30.0, n)
    d = StepDemand(v0, np.clip(v0 + rng.uniform(-3.0, 2.0, n), 0.0, None), np.zeros(n),
                   np.full(n, 22.0), 1.0)
    c = VoltControls(mode=rng.integers(2, 5, n), engine_power_w=rng.uniform(0.0, 75e3, n),
                     regen_fraction=np.ones(n))
    raw, _ = volt_step(volt(), st, d, c, limit_surplus=False)
    lim, _ = volt_step(volt(), st, d, c)
    before, after = engine_surplus_w(raw), engine_surplus_w(lim)
    hit = before > 1.0
    assert hit.sum() > 20  # the batch has such requests, refused charge and overdrive
    assert np.any(raw.unmet_batt_w < -1.0) and np.any(raw.axle_power_w > raw.wheel_power_w + 1)
    assert np.all(after < 0.02 * before + 5.0)  # what remains after the passes is small
    assert np.all(lim.fuel_g[hit] < raw.fuel_g[hit])  # no fuel for power no one takes
    # rows without a surplus are solved once, as given
    for f in ("fuel_g", "soc", "engine_torque_nm", "axle_power_w"):
        np.testing.assert_array_equal(getattr(lim, f)[~hit], getattr(raw, f)[~hit])
    assert np.all(lim.unmet_wheel_w >= -5.0)  # no axle overdrive left
