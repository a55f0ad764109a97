"""Cycle-level energy audit (docs/design.md "Energy audit").

cells (OCV I) + unmet = battery loss + road work + drivetrain losses + accessories
+ friction braking + change in kinetic and potential energy, over whole cycles,
for the single-speed Bolt (max-regen rule) and the two-speed Bolt (best-gear rule).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from evgym.controllers.bev import best_gear, max_regen
from evgym.cycles import load_cycle
from evgym.simulate import AUDIT_SINKS, simulate_bev
from evgym.vehicles import load_vehicle

AUDIT_TOLERANCE = 0.005  # relative to the energy the cells release while driving
CYCLES = ("udds", "hwfet", "us06", "wltc3b")
SETUPS = {"bolt": max_regen, "bolt2": best_gear}


@cache
def run(vehicle: str, cycle: str):
    return simulate_bev(load_vehicle(vehicle), load_cycle(cycle), SETUPS[vehicle], init_soc=0.9)


CASES = [pytest.param(v, c, id=f"{v}-{c}") for v in SETUPS for c in CYCLES]


@pytest.mark.parametrize(("vehicle", "cycle"), CASES)
def test_audit_closes(vehicle, cycle):
    sim = run(vehicle, cycle)
    err = sim.audit_error()
    assert err.shape == (1,)
    assert np.all(np.isfinite(err))
    assert abs(float(err[0])) < AUDIT_TOLERANCE
    assert abs(sim.summary()["energy_audit_error"]) < AUDIT_TOLERANCE


@pytest.mark.parametrize(("vehicle", "cycle"), CASES)
def test_no_unmet_energy_and_soc_decreases(vehicle, cycle):
    sim = run(vehicle, cycle)
    s = sim.summary()
    assert s["unmet_energy_wh"] < 1.0
    assert sim.total_wh("unmet_wheel_w")[0] < 1.0
    # the battery's charge limit never had to clip a regen request either
    assert -np.clip(sim.trace["unmet_batt_w"], None, 0).sum() * sim.dt_s / 3600.0 < 1.0
    assert s["final_soc"] < s["initial_soc"] == 0.9
    assert np.all(np.diff(sim.trace["soc"][:, 0]) <= 1e-3)  # no jumps
    assert s["battery_energy_wh"] > 0.0


@pytest.mark.parametrize(("vehicle", "cycle"), CASES)
def test_audit_terms_are_physical(vehicle, cycle):
    sim = run(vehicle, cycle)
    t = sim.trace
    # kinetic energy: cycles start and end at rest, so the net is zero
    assert abs(sim.total_wh("kinetic_power_w")[0]) < 1e-6
    # flat bundled cycles: no potential energy
    assert abs(sim.total_wh("grade_power_w")[0]) < 1e-9
    for sink in AUDIT_SINKS:
        if sink not in ("kinetic_power_w", "grade_power_w", "sync_power_w"):
            assert sim.total_wh(sink)[0] >= 0.0, sink
    # net cell energy = net battery terminal energy + internal loss
    assert sim.total_wh("cell_power_w")[0] == pytest.approx(
        sim.total_wh("batt_power_w")[0] + sim.total_wh("batt_loss_w")[0], rel=1e-9)
    # SOC change matches the charge drawn
    q = load_vehicle(vehicle).battery.capacity_c
    charge = t["batt_current_a"][:, 0].sum() * sim.dt_s
    assert t["soc"][-1, 0] == pytest.approx(0.9 - charge / q, rel=1e-9)


def test_audit_detects_a_missing_sink():
    """Guard: the audit metric is sensitive to a dropped loss term."""
    sim = run("bolt", "udds")
    trace = dict(sim.trace)
    trace["mot_loss_w"] = np.zeros_like(trace["mot_loss_w"])
    broken = type(sim)(vehicle=sim.vehicle, cycle=sim.cycle, dt_s=sim.dt_s, trace=trace,
                       initial_soc=sim.initial_soc)
    assert abs(float(broken.audit_error()[0])) > 10 * AUDIT_TOLERANCE


def test_batched_audit_matches_single():
    cyc = load_cycle("udds").segment(0.0, 300.0)
    p = load_vehicle("bolt2")
    one = simulate_bev(p, cyc, best_gear)
    many = simulate_bev(p, cyc, best_gear, batch=3)
    np.testing.assert_allclose(many.audit_error(), one.audit_error()[0], atol=1e-12)
    np.testing.assert_allclose(many.trace["soc"][-1], one.trace["soc"][-1, 0], rtol=1e-12)
