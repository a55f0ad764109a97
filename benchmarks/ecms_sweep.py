"""Sweep the A-ECMS weights on a cycle the benchmark does not score (WLTC 3b).

    python benchmarks/ecms_sweep.py [--cycles wltc3b] [--s0 2.9,3.1,3.3,3.5]
                                    [--kp 30,60,120] [--ki 0] [--start-penalty-kj 0,10]
                                    [--rank costate|j1711] [--json]

The defaults of :class:`agents.ecms.ECMSParams` (s0 3.1, k_p 120, 10 kJ start
penalty) are the first row of this script's default run on WLTC 3b, a cycle
``evgym benchmark`` does not score (225 s here). It runs the A-ECMS over the grid
of equivalence factor ``s0``, SOC gain ``k_p`` (and integral gain ``k_i``,
default 0 only) and extra engine-start penalty, charge sustaining with a warm
engine from SOC 0.17 as the benchmark does, and prints each setting's SOC-corrected
fuel (SAE J1711 style, as the harness reports it), its gap to the
DP optimum on the same cycle under that correction and with the SOC change priced
at the DP's own marginal value of SOC (its costate), and the final SOC. The table
is ranked by the costate gap (``--rank costate``, the default): J1711 credits a
surplus at the 0.30 average engine-to-battery efficiency, below the marginal
efficiency of charging, so a ranking by it rewards settings that end high (see
``docs/dp.md``). Nothing is changed by it: pick from its table by hand.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents import harness  # noqa: E402
from agents.ecms import ECMSAgent, ECMSParams  # noqa: E402
from agents.protocol import register_agent  # noqa: E402


def floats(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}") from exc
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values


def ecms_variant(name: str, params: ECMSParams) -> None:
    """Register an ``ecms`` agent named ``name`` with fixed weights."""

    class Variant(ECMSAgent):
        def __init__(self, env, **kwargs):
            super().__init__(env, params=params, **kwargs)

    Variant.name = name
    register_agent(name, Variant, action_mode="mode+power", vehicles=("volt",))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", default="wltc3b", help="comma-separated cycles (default wltc3b)")
    ap.add_argument("--s0", type=floats, default=[2.9, 3.1, 3.3, 3.5])
    ap.add_argument("--kp", type=floats, default=[30.0, 60.0, 120.0])
    ap.add_argument("--ki", type=floats, default=[0.0])
    ap.add_argument("--start-penalty-kj", type=floats, default=[0.0, 10.0])
    ap.add_argument("--rank", choices=("costate", "j1711"), default="costate",
                    help="order of the table: gap at the DP's costate (default) or J1711")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    cycles = [c for c in args.cycles.split(",") if c]
    t0 = time.perf_counter()
    dp = harness.evaluate("volt", ["dp"], cycles)
    dp_costs = {r["cycle"]: r["soc_corrected_fuel_g"] for r in dp}
    costates = {r["cycle"]: r["dp_costate_g_per_soc"] for r in dp}
    default = ECMSParams()
    rows = []
    for s0, kp, ki, start_kj in itertools.product(args.s0, args.kp, args.ki,
                                                  args.start_penalty_kj):
        params = ECMSParams(s0=s0, kp=kp, ki=ki, start_penalty_j=start_kj * 1e3)
        name = f"ecms-s0={s0:g}-kp={kp:g}-ki={ki:g}-start={start_kj:g}kj"
        ecms_variant(name, params)
        runs = harness.evaluate("volt", [name], cycles)
        harness.add_gap_to_dp(runs + dp)  # both gaps, against the DP rows
        for r in runs:
            rows.append({"s0": s0, "kp": kp, "ki": ki, "start_penalty_kj": start_kj,
                         "default": params == default, "cycle": r["cycle"],
                         "soc_corrected_fuel_g": r["soc_corrected_fuel_g"],
                         "gap_to_dp": r["gap_to_dp"],
                         "gap_to_dp_at_costate": r["gap_to_dp_at_costate"],
                         "final_soc": r["final_soc"]})
    if args.json:
        print(json.dumps({"dp": dp_costs, "dp_costate_g_per_soc": costates, "rows": rows},
                         indent=2))
        return 0
    print("  ".join(f"DP {c}: {g:.1f} g" for c, g in dp_costs.items()))
    print(f"{'s0':>5} {'k_p':>6} {'k_i':>5} {'start kJ':>8} {'cycle':>7} {'SOC-corr. g':>11} "
          f"{'gap %':>7} {'costate %':>9} {'final SOC':>9}")
    key = "gap_to_dp_at_costate" if args.rank == "costate" else "gap_to_dp"
    for r in sorted(rows, key=lambda r: (r["cycle"], r[key])):
        mark = "  <- default" if r["default"] else ""
        print(f"{r['s0']:>5g} {r['kp']:>6g} {r['ki']:>5g} {r['start_penalty_kj']:>8g} "
              f"{r['cycle']:>7} "
              f"{r['soc_corrected_fuel_g']:>11.1f} {100 * r['gap_to_dp']:>+7.2f} "
              f"{100 * r['gap_to_dp_at_costate']:>+9.2f} {r['final_soc']:>9.4f}{mark}")
    print(f"\n{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
