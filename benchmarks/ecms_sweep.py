"""Sweep the A-ECMS weights on a cycle the benchmark does not score (WLTC 3b).

    python benchmarks/ecms_sweep.py [--cycles wltc3b] [--s0 2.8,2.9] [--kp 15,30]
                                    [--ki 0] [--start-penalty-kj 0]
                                    [--terminal-horizon-s 120] [--regen-reserve 0.7]
                                    [--lookahead-s 0,20]
                                    [--rank j1711-valid|costate|j1711] [--json]

The defaults of :class:`evgym.agents.ecms.ECMSParams` (s0 2.8, k_p 15, no extra start
penalty, terminal horizon 120 s, regen reserve 0.7, look-ahead 20 s) are the first
row of this script's default run on WLTC 3b, a cycle ``evgym benchmark`` does not
score (the reserve is the physics' share, not swept: ``agents/ecms.py``); a row
with the instantaneous A-ECMS's weights (``evgym.agents.ecms.INSTANTANEOUS``: s0 2.9, k_p
120, 10 kJ, reserve 0.3, no look-ahead) is marked when the grid holds it. It runs
the A-ECMS over the grid of equivalence factor ``s0``, SOC gain ``k_p`` (and integral gain ``k_i``,
default 0 only), extra engine-start penalty, terminal horizon ``H`` (k_p x (1 + H /
time to go)), regen reserve (the SOC reference lowered by that share of the
kinetic energy) and look-ahead (the receding-horizon cost to go over the next
seconds of the cycle), charge sustaining with a warm engine from SOC 0.17 as the
benchmark does, and prints each setting's SOC-corrected fuel (SAE J1711 style, as
the harness reports it), its gap to the DP optimum on the same cycle under that
correction and with the SOC change priced at the DP's own marginal value of SOC
(its costate), the final SOC and the net energy change (NEC, battery energy change
/ fuel energy). The default ranking (``--rank j1711-valid``) is by the J1711 gap
with the runs inside J1711's 1 % NEC window first: J1711 credits a surplus at the
0.30 average engine-to-battery efficiency, above the marginal value of SOC, so a
ranking by the J1711 gap alone rewards settings that end high (see
``docs/dp.md``), and J1711 itself holds the NEC within 1 % for that reason. Nothing
is changed by it: pick from its table by hand.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evgym.agents import harness  # noqa: E402
from evgym.agents.ecms import INSTANTANEOUS, ECMSAgent, ECMSParams  # noqa: E402
from evgym.agents.protocol import register_agent  # noqa: E402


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
    ap.add_argument("--s0", type=floats, default=[2.8, 2.9])
    ap.add_argument("--kp", type=floats, default=[15.0, 30.0])
    ap.add_argument("--ki", type=floats, default=[0.0])
    ap.add_argument("--start-penalty-kj", type=floats, default=[0.0])
    ap.add_argument("--terminal-horizon-s", type=floats, default=[120.0],
                    help="k_p x (1 + H / time to go); 0: constant k_p")
    ap.add_argument("--regen-reserve", type=floats, default=[0.7],
                    help="SOC target lowered by this share of the kinetic energy")
    ap.add_argument("--lookahead-s", type=floats, default=[0.0, 20.0],
                    help="look-ahead over the known cycle, s; 0: the instantaneous A-ECMS")
    ap.add_argument("--rank", choices=("j1711-valid", "costate", "j1711"),
                    default="j1711-valid",
                    help="order of the table: J1711 gap with the runs inside its 1 %% NEC "
                         "window first (default), the gap at the DP's costate, or J1711")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    cycles = [c for c in args.cycles.split(",") if c]
    t0 = time.perf_counter()
    dp = harness.evaluate("volt", ["dp"], cycles)
    dp_costs = {r["cycle"]: r["soc_corrected_fuel_g"] for r in dp}
    costates = {r["cycle"]: r["dp_costate_g_per_soc"] for r in dp}
    default = ECMSParams()
    rows = []
    for s0, kp, ki, start_kj, horizon, reserve, look in itertools.product(
            args.s0, args.kp, args.ki, args.start_penalty_kj, args.terminal_horizon_s,
            args.regen_reserve, args.lookahead_s):
        params = ECMSParams(s0=s0, kp=kp, ki=ki, start_penalty_j=start_kj * 1e3,
                            terminal_horizon_s=horizon, regen_reserve_fraction=reserve,
                            lookahead_s=look)
        name = (f"ecms-s0={s0:g}-kp={kp:g}-ki={ki:g}-start={start_kj:g}kj-h={horizon:g}s"
                f"-ke={reserve:g}-look={look:g}s")
        ecms_variant(name, params)
        runs = harness.evaluate("volt", [name], cycles)
        harness.add_gap_to_dp(runs + dp)  # both gaps, against the DP rows
        for r in runs:
            rows.append({"s0": s0, "kp": kp, "ki": ki, "start_penalty_kj": start_kj,
                         "terminal_horizon_s": horizon, "regen_reserve": reserve,
                         "lookahead_s": look,
                         "default": params == default,
                         "instantaneous": params == INSTANTANEOUS, "cycle": r["cycle"],
                         "soc_corrected_fuel_g": r["soc_corrected_fuel_g"],
                         "gap_to_dp": r["gap_to_dp"],
                         "gap_to_dp_at_costate": r["gap_to_dp_at_costate"],
                         "final_soc": r["final_soc"],
                         "nec": r["soc_correction_nec"],
                         "within_j1711": r["soc_correction_within_j1711"]})
    if args.json:
        print(json.dumps({"dp": dp_costs, "dp_costate_g_per_soc": costates, "rows": rows},
                         indent=2))
        return 0
    print("  ".join(f"DP {c}: {g:.1f} g" for c, g in dp_costs.items()))
    print(f"{'s0':>5} {'k_p':>6} {'k_i':>5} {'start kJ':>8} {'H s':>5} {'KE':>4} "
          f"{'look s':>6} {'cycle':>7} "
          f"{'SOC-corr. g':>11} {'gap %':>7} {'costate %':>9} {'final SOC':>9} {'NEC %':>6}")

    def order(r):
        if args.rank == "costate":
            return (r["cycle"], r["gap_to_dp_at_costate"])
        if args.rank == "j1711":
            return (r["cycle"], r["gap_to_dp"])
        return (r["cycle"], not r["within_j1711"], r["gap_to_dp"])

    for r in sorted(rows, key=order):
        mark = ("  <- default" if r["default"]
                else "  <- instantaneous (INSTANTANEOUS)" if r["instantaneous"] else "")
        print(f"{r['s0']:>5g} {r['kp']:>6g} {r['ki']:>5g} {r['start_penalty_kj']:>8g} "
              f"{r['terminal_horizon_s']:>5g} {r['regen_reserve']:>4g} "
              f"{r['lookahead_s']:>6g} {r['cycle']:>7} "
              f"{r['soc_corrected_fuel_g']:>11.1f} {100 * r['gap_to_dp']:>+7.2f} "
              f"{100 * r['gap_to_dp_at_costate']:>+9.2f} {r['final_soc']:>9.4f} "
              f"{100 * r['nec']:>+6.2f}{mark}")
    print(f"\n{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
