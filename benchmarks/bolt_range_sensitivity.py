"""Where the single-speed Bolt's EPA range stands against the paper's, and why.

    python benchmarks/bolt_range_sensitivity.py [--json]

bolt_bev_model_validated's model gives 380 km (158 Wh/km adjusted). This script
recomputes the range of ``evgym range --vehicle bolt`` (55 % UDDS + 45 % HWFET
battery Wh/km, divided by 0.7, 60 kWh nominal: the method of
:func:`evgym.simulate.epa_range`) with one modelling choice changed at a time,
so the size of each is measured rather than argued:

- ``stock``: the bundled ``bolt`` vehicle, what ``evgym range`` reports;
- ``regen to standstill``: the regeneration speed ramp (none below 5 km/h, full
  above 17 km/h: generic_ev_energy_model, a requirement of issue 2) moved to
  0.01 / 0.02 m/s. The paper's own model has no ramp: its eqs. (1)-(2) send the
  whole mechanical power, braking included, through the machine;
- ``smooth trace``: the 1 Hz cycle interpolated by a shape-preserving cubic
  (PCHIP) onto 0.1 s steps, instead of 1 s steps with constant acceleration
  (piecewise-linear speed). The paper differentiates the 1 Hz speed by central
  differences (its eq. 7), which also smooths the acceleration;
- ``no-load machine loss in ABC``: the machine's speed-only losses (iron
  hysteresis and eddy, windage, the constant) set to zero, as if the
  coast-down coefficients, measured with the machine spinning, held all of them.
  The copper loss (with the field-weakening current) stays. This is the other
  end of what the synthesized map allows, not a model anyone should run;
- ``inverter f_sw 5 kHz`` / ``15 kHz``, ``inverter E_rr 0 mJ`` / ``30 mJ``: the
  inverter coefficients derived again from the same device data
  (``evgym.physics.inverter.sized_igbt_coefficients``, see
  configs/vehicles/bolt.yaml) with one of its assumptions changed: the
  switching frequency (10 kHz) and the diode recovery energy (15 mJ);
- ``inverter as set before the voltage bound``: the coefficients (10 W/A,
  0.008 W/A^2) that had been chosen to put the inverter map's peak at the
  paper's 98 % while the phase current could exceed the bridge voltage limit.

None of these is a calibration: the bundled configuration stays as it is.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from scipy.interpolate import PchipInterpolator  # noqa: E402

from evgym.controllers.bev import max_regen  # noqa: E402
from evgym.cycles import load_cycle  # noqa: E402
from evgym.cycles.cycle import DriveCycle  # noqa: E402
from evgym.discrepancy.effects import set_key  # noqa: E402
from evgym.physics.inverter import sized_igbt_coefficients  # noqa: E402
from evgym.simulate import simulate_bev  # noqa: E402
from evgym.vehicles.loader import (  # noqa: E402
    load_vehicle,
    read_vehicle_mapping,
    resolve_vehicle_path,
    vehicle_from_mapping,
)

PAPER_RANGE_KM = 380.0  # bolt_bev_model_validated, "Model Performance ... EPA Range"
WEIGHTS = {"udds": 0.55, "hwfet": 0.45}  # EPA two-cycle weighting
ADJUSTMENT = 0.7  # EPA real-world adjustment of the two-cycle consumption

BOLT = load_vehicle("bolt")


def inverter_keys(**changes) -> dict:
    """Config keys of the Bolt inverter from the device data
    (:func:`evgym.physics.inverter.sized_igbt_coefficients`, for the bundled Bolt's
    machine rating and inverter reference voltage) with ``changes``."""
    k_lin, k_quad = sized_igbt_coefficients(BOLT.machine.rated_current_a,
                                            BOLT.inverter.reference_voltage_v, **changes)
    return {"inverter.linear_loss_w_per_a": float(k_lin),
            "inverter.quadratic_loss_w_per_a2": float(k_quad)}


# config keys each variant sets on the bundled bolt (dotted, as in effect configs)
VARIANTS = {
    "stock": {},
    "regen to standstill": {"regen.cutoff_speed_mps": 0.01, "regen.full_speed_mps": 0.02},
    "smooth trace": {},
    "no-load machine loss in ABC": {
        "machine.hysteresis_w_per_radps": 0.0, "machine.eddy_w_per_radps2": 0.0,
        "machine.windage_w_per_radps3": 0.0, "machine.constant_loss_w": 0.0},
    "inverter f_sw 5 kHz": inverter_keys(switching_hz=5e3),
    "inverter f_sw 15 kHz": inverter_keys(switching_hz=15e3),
    "inverter E_rr 0 mJ": inverter_keys(recovery_energy_j=0.0),
    "inverter E_rr 30 mJ": inverter_keys(recovery_energy_j=30e-3),
    "inverter as set before the voltage bound": {
        "inverter.linear_loss_w_per_a": 10.0, "inverter.quadratic_loss_w_per_a2": 0.008},
}


def smooth_cycle(cycle: DriveCycle, dt_s: float = 0.1) -> DriveCycle:
    """The cycle's 1 Hz speeds through a PCHIP interpolant (no overshoot below 0)."""
    t = np.arange(cycle.time_s[0], cycle.time_s[-1] + 1e-9, dt_s)
    v = np.clip(PchipInterpolator(cycle.time_s, cycle.speed_mps)(t), 0.0, None)
    return DriveCycle(name=cycle.name, time_s=t, speed_mps=v, grade=None,
                      source=f"{cycle.source} (PCHIP, dt_s={dt_s:g})")


def epa_range_km(params, cycles: dict) -> dict:
    wh_per_km = {name: simulate_bev(params, c, max_regen, init_soc=0.9).summary()["wh_per_km"]
                 for name, c in cycles.items()}
    combined = sum(WEIGHTS[n] * wh_per_km[n] for n in WEIGHTS)
    adjusted = combined / ADJUSTMENT
    return {**{f"{n}_wh_per_km": w for n, w in wh_per_km.items()},
            "adjusted_wh_per_km": adjusted,
            "range_km": params.battery.nominal_energy_wh / adjusted}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = ap.parse_args()
    base = read_vehicle_mapping(resolve_vehicle_path("bolt"))
    bundled = {n: load_cycle(n) for n in WEIGHTS}
    rows = []
    t0 = time.perf_counter()
    for label, keys in VARIANTS.items():
        mapping = copy.deepcopy(base)
        for key, value in keys.items():
            set_key(mapping, key, value)
        params = vehicle_from_mapping(mapping, source=f"bolt ({label})")
        cycles = ({n: smooth_cycle(c) for n, c in bundled.items()} if label == "smooth trace"
                  else bundled)
        r = epa_range_km(params, cycles)
        r["variant"] = label
        r["vs_paper"] = r["range_km"] / PAPER_RANGE_KM - 1.0
        rows.append(r)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'variant':<42} {'UDDS Wh/km':>10} {'HWFET Wh/km':>11} {'adjusted':>9} "
          f"{'range km':>9} {'vs paper':>9}")
    for r in rows:
        print(f"{r['variant']:<42} {r['udds_wh_per_km']:>10.2f} {r['hwfet_wh_per_km']:>11.2f} "
              f"{r['adjusted_wh_per_km']:>9.1f} {r['range_km']:>9.1f} "
              f"{100 * r['vs_paper']:>+8.1f}%")
    print(f"\npaper's model: {PAPER_RANGE_KM:.0f} km (158 Wh/km adjusted); "
          f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
