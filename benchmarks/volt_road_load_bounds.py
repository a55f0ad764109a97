"""How far the Volt's figures move with its road load, within what the sources allow.

    python benchmarks/volt_road_load_bounds.py [--json]       # ~4 min on 2 cores

The Volt's A, B, C (configs/vehicles/volt_gen2.yaml) come from FASTSim's vehicle
row (rolling coefficient 0.007, Cd 0.30 x frontal area 2.565 m^2 = 0.77 m^2,
no speed-linear term), not from EPA's coast-down target coefficients, which
could not be found for the 2016-2019 Volt in the project's sources. This script
bounds the effect instead: it writes temporary copies of the bundled YAML with
one road-load change each (the bundled file is not touched) and runs
``evgym simulate --config COPY --cycle C --mode cs|cd --json`` on UDDS, HWFET
and US06 (CS: cold start at 22 degC, the CLI's default; CD from SOC 0.9).

The bounds come from the one car for which the project has both FASTSim's row
and EPA's coefficients, the 2017 Bolt (bolt_bev_model_validated Table 2 against
shared/data/reference/fastsim_vehdb_volt_bolt.csv), which rides on the same
215/50 R17 tyres and weighs about as much:

- ``C x 0.847``: the Bolt's EPA C (0.4207 N/(m/s)^2) over the C of its FASTSim
  row (0.5 x 1.2041 x 0.29 x 2.845 = 0.4967): FASTSim's aero term is 18 % high;
- ``C x 1.10``: ASSUMPTION, a symmetric upper bound for a frontal area that is
  an estimate (no source gives the Volt's C higher than FASTSim's);
- ``B = 2.008``: the Bolt's EPA B (N/(m/s)), where FASTSim has none;
- ``Bolt-shaped``: all of the Bolt's EPA/FASTSim differences carried over at
  once (A x 1.035, B = 2.008, C x 0.847) and the final drive's 0.98 set to
  1.0, because EPA's coefficients already hold the driveline drag (as the
  Bolt config does).
"""

from __future__ import annotations

import argparse
import copy
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "configs" / "vehicles" / "volt_gen2.yaml"
CYCLES = ("udds", "hwfet", "us06")
BOLT_C_RATIO = 0.4207 / (0.5 * 1.2041 * 0.29 * 2.845)  # EPA over FASTSim, 0.847
BOLT_A_RATIO = 126.3295 / (0.0073 * 1705.0 * 9.80665)  # EPA over FASTSim, 1.035
BOLT_B = 2.0079  # bolt_bev_model_validated Table 2, N/(m/s)


def variants(road: dict) -> dict[str, dict]:
    c = road["c_n_per_mps2"]
    return {
        "baseline (FASTSim row)": {},
        "C x 0.847": {"road.c_n_per_mps2": c * BOLT_C_RATIO},
        "C x 1.10": {"road.c_n_per_mps2": c * 1.10},
        "B = 2.008": {"road.b_n_per_mps": BOLT_B},
        "Bolt-shaped": {"road.a_n": road["a_n"] * BOLT_A_RATIO, "road.b_n_per_mps": BOLT_B,
                        "road.c_n_per_mps2": c * BOLT_C_RATIO,
                        "drive_unit.final_drive_efficiency": 1.0},
    }


def simulate(config: Path, cycle: str, mode: str) -> dict:
    # the evgym command installed beside this interpreter (evgym has no __main__)
    evgym = str(Path(sys.executable).with_name("evgym"))
    cmd = [evgym, "simulate", "--config", str(config), "--cycle", cycle, "--mode", mode, "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT).stdout
    s = json.loads(out)
    return {k: s[k] for k in ("fuel_g", "soc_corrected_fuel_g", "wh_per_km", "final_soc")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    base = yaml.safe_load(BASE.read_text(encoding="utf-8"))
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, keys) in enumerate(variants(base["road"]).items()):
            m = copy.deepcopy(base)
            for dotted, value in keys.items():
                section, key = dotted.split(".")
                m[section][key] = float(value)
            path = Path(tmp) / f"volt_road_{k}.yaml"
            path.write_text(yaml.safe_dump(m, sort_keys=False), encoding="utf-8")
            rows[label] = {f"{c}_{mode}": simulate(path, c, mode)
                           for c in CYCLES for mode in ("cs", "cd")}
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    ref = rows["baseline (FASTSim row)"]
    print("| road load | " + " | ".join(f"{c.upper()} CS g (SOC-corr., change)" for c in CYCLES)
          + " | " + " | ".join(f"{c.upper()} CD Wh/km" for c in CYCLES) + " |")
    print("| --- " * (1 + 2 * len(CYCLES)) + "|")
    for label, r in rows.items():
        cs = []
        for c in CYCLES:
            x, x0 = r[f"{c}_cs"], ref[f"{c}_cs"]
            corr = x["soc_corrected_fuel_g"]
            cs.append(f"{x['fuel_g']:.1f} ({corr:.1f}, {corr - x0['soc_corrected_fuel_g']:+.1f})")
        cd = [f"{r[f'{c}_cd']['wh_per_km']:.1f} "
              f"({100 * (r[f'{c}_cd']['wh_per_km'] / ref[f'{c}_cd']['wh_per_km'] - 1):+.1f} %)"
              for c in CYCLES]
        print(f"| {label} | " + " | ".join(cs + cd) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
