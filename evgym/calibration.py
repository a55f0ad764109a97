"""The Volt's map-based fuel penalties against the thesis's models.

Two checks of the Volt's penalties against what volt_gen2_energy_thesis builds:
the thermal penalties calibrated to the thesis's own decomposition (below), and
the transient penalty map against the mean-value engine model it is meant to
reproduce (:func:`transient_map_check`).

volt_gen2_energy_thesis 3.2.1.6 models the ANL UDDS charge-sustaining cold-start
test 61607029 (405 g measured) with its dynamic engine model: 401 g with the fuel
penalties of its Fig. 3.4 (catalyst heating, cold start, cranking) and 367 g
without them, so those penalties are 34 g, 8.5 % of the run. The thesis tuned its
thermal parameters to ANL data that are not available here and prints no
magnitudes; ours (``penalties`` in configs/vehicles/volt_gen2.yaml) are physical
assumptions whose shapes (fraction of the fuel rate below light-off; fraction
falling linearly to zero at 55 degC coolant; grams per start growing as the coolant
is colder and the start speed higher) stay as they are. This module fits the one
scale ``k`` on their four magnitudes that gives the thesis's share on the thesis's
test, a calibration to the thesis's model, not to the 405 g measurement.

Test conditions, from the thesis's own evidence: its Table B.7 lists 61607029 at a
test-cell temperature of 29 degC three times (Figs. 3.5, 3.7 and 3.37(b)), while
the caption of Fig. 3.7 says 22 degC, which Table B.8 gives for a different test
(61607012, the WOT catalyst-heating case of Fig. 3.9). The table is the test log;
29 degC is taken. The table names a climate-control setting ("72F auto") for every
-7 degC test and none for 61607029, so the test ran without climate control: the
calibration runs with the HVAC load off. The run is the package's own: the
rule-based supervisor, charge sustaining from the target SOC, coolant and catalyst
soaked at 29 degC.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from evgym.cycles import load_cycle
from evgym.physics.engine import simulate_trajectory
from evgym.simulate import simulate_volt

THESIS_TEST_AMBIENT_C = 29.0
"""Test cell of ANL test 61607029 (volt_gen2_energy_thesis Table B.7)."""
THESIS_MEASURED_G = 405.0
"""Fuel of ANL test 61607029, UDDS CS cold (volt_gen2_energy_thesis 3.2.1.6)."""
THESIS_MODEL_WITH_G = 401.0
"""The thesis's dynamic model with its fuel penalties (3.2.1.6)."""
THESIS_MODEL_WITHOUT_G = 367.0
"""The thesis's dynamic model without them (3.2.1.6)."""
THESIS_THERMAL_SHARE = 1.0 - THESIS_MODEL_WITHOUT_G / THESIS_MODEL_WITH_G
"""Share of the run's fuel the thermal penalties cost in the thesis's model (8.5 %)."""

MAGNITUDES = ("catalyst_heating_extra", "cold_start_extra_at_ref", "cold_start_extra_max",
              "cranking_warm_g")
"""The penalty magnitudes the common scale multiplies (the shapes stay)."""
THERMAL_FLAGS = ("catalyst_heating_enabled", "cold_start_enabled", "cranking_enabled")


def thesis_test_params(p):
    """``p`` as in the thesis's test: no climate-control load."""
    return dataclasses.replace(p, aux=dataclasses.replace(p.aux, hvac_enabled=False))


def scaled(p, k: float):
    """``p`` with the four thermal-penalty magnitudes multiplied by ``k``."""
    pen = p.penalties
    return dataclasses.replace(p, penalties=dataclasses.replace(
        pen, **{n: getattr(pen, n) * k for n in MAGNITUDES}))


def thesis_test_run(p, *, thermal: bool = True) -> dict:
    """Summary of the thesis's test (UDDS CS cold at 29 degC, no HVAC) with ``p``;
    ``thermal=False``: with the three thermal penalties off."""
    q = thesis_test_params(p)
    if not thermal:
        q = dataclasses.replace(q, penalties=dataclasses.replace(
            q.penalties, **{f: False for f in THERMAL_FLAGS}))
    return simulate_volt(q, load_cycle("udds"), mode="cs", cold_start=True,
                         ambient_c=THESIS_TEST_AMBIENT_C).summary()


def thermal_share(p) -> tuple[float, dict, dict]:
    """(1 - fuel without / fuel with the thermal penalties, run with, run without)
    on the thesis's test: the measure of the thesis's 34 g / 401 g."""
    on, off = thesis_test_run(p), thesis_test_run(p, thermal=False)
    return 1.0 - off["fuel_g"] / on["fuel_g"], on, off


def fit_thermal_scale(p, target: float = THESIS_THERMAL_SHARE, *, lo: float = 0.2,
                      hi: float = 8.0, xtol: float = 1e-4) -> float:
    """The scale ``k`` on :data:`MAGNITUDES` of ``p`` whose thermal share on the
    thesis's test is ``target`` (Brent's method; the share grows with ``k``)."""
    from scipy.optimize import brentq

    def gap(k):
        return thermal_share(scaled(p, k))[0] - target

    g_lo, g_hi = gap(lo), gap(hi)
    if g_lo > 0.0 or g_hi < 0.0:
        raise ValueError(f"the thermal share {target:.4f} is not reached for scales in "
                         f"[{lo:g}, {hi:g}] (share {g_lo + target:.4f} .. {g_hi + target:.4f})")
    return float(brentq(gap, lo, hi, xtol=xtol))


def running_stretches(on) -> list[tuple[int, int]]:
    """[start, stop) sample ranges where ``on`` is True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(on, dtype=int), [0]])))
    return [(int(a), int(b)) for a, b in edges.reshape(-1, 2)]


def transient_map_check(params, result, step_s: float | None = None) -> dict:
    """The grams the step charged from the transient penalty map over a Volt run
    against the excess fuel of the mean-value engine model run continuously along
    the same engine trajectory (``evgym.physics.engine.simulate_trajectory``).

    ``result``: a :func:`evgym.simulate.simulate_volt` result (first batch row) with
    ``params``. Each running stretch of two samples or more starts in steady state
    at its first running sample (the step charges no transient on an engine start),
    follows linear ramps between the samples and is held to settle after the last
    one; all stretches run as one batch. ``step_s``: the MVEM integration step
    (default the engine's ``sim_step_s``). Returns the stretches with their
    ``(start, stop)``, the MVEM excess per stretch and in all, and the map's grams
    per stretch and in all (``pen_transient_g`` / ``penalties.transient_scale``).
    """
    pen = params.penalties
    scale = float(pen.transient_scale)
    if not pen.transient_enabled or scale <= 0.0:
        raise ValueError("the vehicle's transient penalty is off: nothing to compare")
    tr = result.trace
    w = tr["engine_speed_radps"][:, 0]
    t = tr["engine_torque_nm"][:, 0]
    map_g = tr["pen_transient_g"][:, 0] / scale
    stretches = [(a, b) for a, b in running_stretches(tr["engine_on"][:, 0].astype(bool))
                 if b - a >= 2]
    if not stretches:
        raise ValueError("the run has no running stretch of two samples or more")
    n = max(b - a for a, b in stretches)
    # one batch row per stretch, held at its last sample to the longest length (a
    # held request adds nothing once settled; the settle tail follows in any case)
    ws = np.stack([np.pad(w[a:b], (0, n - (b - a)), mode="edge") for a, b in stretches])
    ts = np.stack([np.pad(t[a:b], (0, n - (b - a)), mode="edge") for a, b in stretches])
    excess = simulate_trajectory(params.engine, result.dt_s, ws, ts, step_s=step_s).excess_g
    mapped = np.array([map_g[a:b].sum() for a, b in stretches])
    return {"stretches": stretches, "mvem_g": excess, "map_g": mapped,
            "mvem_excess_g": float(excess.sum()), "map_sum_g": float(mapped.sum())}
