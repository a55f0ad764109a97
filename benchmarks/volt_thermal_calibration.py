"""Fit the Volt's thermal fuel-penalty magnitudes to the thesis's decomposition.

Run from the repository root::

    python benchmarks/volt_thermal_calibration.py          # fit and print
    python benchmarks/volt_thermal_calibration.py --json calib.json

It runs the thesis's test as :mod:`evgym.calibration` defines it (UDDS charge
sustaining, cold start at 29 degC, no climate control, the rule-based supervisor)
with the penalties of configs/vehicles/volt_gen2.yaml, with and without the three
thermal ones, and fits the one scale ``k`` on their four magnitudes that makes
their share 1 - 367/401 (8.5 %). It prints ``k`` relative to the YAML as it is and
the magnitudes to write there; on a calibrated YAML ``k`` is 1 to within the fit's
tolerance. About 40 s on one core.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    from evgym import calibration as cal
    from evgym.vehicles import load_vehicle

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="FILE", help="also write the result as JSON")
    args = ap.parse_args(argv)

    p = load_vehicle("volt")
    t0 = time.perf_counter()
    share0, on0, off0 = cal.thermal_share(p)
    print(f"thesis test (UDDS CS cold, {cal.THESIS_TEST_AMBIENT_C:g} degC, no HVAC), YAML as "
          f"is: {on0['fuel_g']:.1f} g with, {off0['fuel_g']:.1f} g without the thermal "
          f"penalties: share {100 * share0:.2f} % (thesis {100 * cal.THESIS_THERMAL_SHARE:.2f} "
          f"%)", flush=True)
    print("fitting the common scale (Brent) ...", flush=True)
    k = cal.fit_thermal_scale(p)
    share, on, off = cal.thermal_share(cal.scaled(p, k))
    out = {
        "scale_vs_yaml": k,
        "magnitudes": {n: getattr(p.penalties, n) * k for n in cal.MAGNITUDES},
        "share": share, "thesis_share": cal.THESIS_THERMAL_SHARE,
        "fuel_with_g": on["fuel_g"], "fuel_without_g": off["fuel_g"],
        "soc_corrected_fuel_with_g": on["soc_corrected_fuel_g"],
        "penalties_g": on["penalties_g"], "final_soc": on["final_soc"],
        "measured_g": cal.THESIS_MEASURED_G,
        "fuel_vs_measured": on["fuel_g"] / cal.THESIS_MEASURED_G - 1.0,
        "wall_s": time.perf_counter() - t0,
    }
    print(f"k = {k:.4f} x the YAML's magnitudes:")
    for n, v in out["magnitudes"].items():
        print(f"  {n}: {v:.4g}")
    print(f"calibrated: {on['fuel_g']:.1f} g with ({on['soc_corrected_fuel_g']:.1f} g "
          f"SOC-corrected), {off['fuel_g']:.1f} g without; share {100 * share:.2f} %; "
          f"{100 * out['fuel_vs_measured']:+.1f} % vs the {cal.THESIS_MEASURED_G:g} g measured; "
          f"penalties {json.dumps({a: round(b, 2) for a, b in on['penalties_g'].items()})}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
