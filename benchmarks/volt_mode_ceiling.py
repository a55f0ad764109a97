"""How close to the DP optimum can a Volt policy get that picks the mode only?

    python benchmarks/volt_mode_ceiling.py [--cycles udds,hwfet,us06]
                                           [--engine-floor-kw 0,10,15,20,25,30]
                                           [--lookahead-s 20]

The ``"mode"`` action of ``evgym/VoltPHEV-v0`` (the bundled ``volt-ppo-mode``
policy's) picks the drive-unit mode; the engine power comes from the env's
built-in charge-sustaining request (wheel demand plus accessories plus an SOC
gain). ``mode-ecms`` below is the A-ECMS of ``evgym.agents.ecms`` restricted to that
action: each step it tries the five modes at the built-in engine power, in one
batched physics call, and keeps the least equivalent-fuel one (the instantaneous
A-ECMS's weights, ``evgym.agents.ecms.INSTANTANEOUS``, no look-ahead). Beside it run the
full A-ECMS (mode x 11 engine power levels, with its look-ahead), the rule-based
supervisor and the DP optimum, all through the evaluation harness on the same warm
charge-sustaining runs. A greedy controller is not the optimum of its action set,
so the table bounds nothing; it shows how much of the gap to DP the engine-power
choice carries.

``--engine-floor-kw`` runs ``mode-ecms`` once per floor of the built-in request
(the env's ``mode_engine_min_power_w``; default only 0, the env's default) and
prints a table of each floor's gap to DP under J1711 and at the DP's costate.
On WLTC 3b, a cycle the evaluation does not score (``--cycles wltc3b
--engine-floor-kw 0,10,15,20,25,30``, 121 s), the costate gap is +4.43 / +3.46 /
+2.73 / +2.70 / +2.82 / +3.80 %.

``--lookahead-s 20`` gives ``mode-ecms`` the full A-ECMS's weights and its look-ahead
(the built-in request priced in each future step): on WLTC 3b +1.93 % (+2.13 % at
the costate), on UDDS / HWFET / US06 +7.6 / +2.1 / +2.9 % (README).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from evgym.agents import harness
from evgym.agents.ecms import INSTANTANEOUS, ECMSAgent, ECMSParams
from evgym.agents.protocol import register_agent
from evgym.vehicles.rows import repeat_rows, take_rows


class ModeOnlyECMS(ECMSAgent):
    """A-ECMS over the five modes at the env's built-in engine power request, with
    the instantaneous A-ECMS's weights (``evgym.agents.ecms.INSTANTANEOUS``: no look-ahead)
    unless given others (``--lookahead-s``: the full agent's weights with that
    look-ahead, the built-in request priced in each future step)."""

    name = "mode-ecms"
    action_mode = "mode"

    def __init__(self, env, params=None, **kwargs):
        super().__init__(env, params=params or INSTANTANEOUS, **kwargs)

    def act(self, obs, info):
        core = self.core
        state, demand = core.state, core.demand_at()
        s = self.step_equivalence_factor(state, demand)
        modes = np.arange(5, dtype=np.int64)
        er = modes >= 2  # LER, FER, HER run the engine

        def request(d):
            rows = repeat_rows(take_rows(state, slice(0, 1)), d.v0_mps.size)
            return np.asarray(core.rule_engine_power_w(rows, d), dtype=float)

        def ahead(future):
            return np.where(er[None, :], request(future)[:, None], 0.0)

        power = np.where(er, float(core.rule_engine_power_w(state, demand)[0]), 0.0)
        cost = self.step_costs(state, demand, s, modes=modes, power=power,
                               power_ahead=ahead)
        return int(np.argmin(cost))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", default="udds,hwfet,us06")
    ap.add_argument("--engine-floor-kw", default="0",
                    help="comma-separated floors of the mode action's engine power, kW")
    ap.add_argument("--lookahead-s", type=float, default=0.0,
                    help="mode-ecms with the full A-ECMS's weights and this look-ahead, s "
                         "(default 0: the instantaneous weights, INSTANTANEOUS)")
    args = ap.parse_args()
    if not args.lookahead_s >= 0.0:
        ap.error(f"--lookahead-s must be >= 0, got {args.lookahead_s}")
    try:
        floors = [float(x) for x in args.engine_floor_kw.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--engine-floor-kw: expected comma-separated numbers, "
                 f"got {args.engine_floor_kw!r}")
    if not floors:
        ap.error("--engine-floor-kw: expected at least one number")
    cycles = [c for c in args.cycles.split(",") if c]
    weights = ECMSParams(lookahead_s=args.lookahead_s) if args.lookahead_s else None

    def factory(env, **kwargs):
        return ModeOnlyECMS(env, params=weights, **kwargs)

    register_agent("mode-ecms", factory, action_mode="mode", vehicles=("volt",))
    t0 = time.perf_counter()
    if floors == [0.0]:
        rows = harness.evaluate("volt", ["rule-based", "mode-ecms", "ecms", "dp"], cycles)
        print(harness.format_table(rows))
        print(f"\n{time.perf_counter() - t0:.0f} s")
        return 0
    dp = harness.evaluate("volt", ["dp"], cycles)
    print(f"{'floor kW':>8} {'cycle':>7} {'SOC-corr. g':>11} {'gap %':>7} {'costate %':>9} "
          f"{'final SOC':>9}")
    for kw in floors:
        runs = []
        for cyc in cycles:
            row, _ = harness.run_episode("volt", "mode-ecms", cyc,
                                         env_kwargs={"mode_engine_min_power_w": kw * 1e3})
            runs.append(row)
        harness.add_gap_to_dp(runs + dp)
        for r in runs:
            print(f"{kw:>8g} {r['cycle']:>7} {r['soc_corrected_fuel_g']:>11.1f} "
                  f"{100 * r['gap_to_dp']:>+7.2f} {100 * r['gap_to_dp_at_costate']:>+9.2f} "
                  f"{r['final_soc']:>9.4f}")
    print(f"\n{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
