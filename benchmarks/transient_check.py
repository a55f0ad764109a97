"""Does the Volt's map-summed transient fuel penalty match the mean-value engine model?

Runs the Volt (rule-based supervisor, charge sustaining, cold start) over a drive
cycle, takes the engine's 1 Hz operating-point trajectory from the trace and runs
the mean-value engine model (``evgym.physics.engine.simulate_trajectory``) along
each running stretch: from steady state at the stretch's first running sample (the
step kernel charges no transient on an engine start), through linear ramps between
the samples, held for ``sim_duration_s`` after the last one. Its excess fuel is
compared with the grams the step kernel charged from the penalty map
(``pen_transient_g``, divided by ``penalties.transient_scale``), and with the MVEM
of each change alone (a ramp over one step from steady state at the run's own
points, held until settled: what a per-step map can at best represent). The gap
between the last two is the model's memory (see the engine module doc).

    python benchmarks/transient_check.py --cycle udds [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

from evgym.calibration import transient_map_check
from evgym.cycles.cycle import load_cycle
from evgym.physics.engine import simulate_transient
from evgym.simulate import simulate_volt
from evgym.vehicles.loader import load_vehicle


def check(vehicle: str, cycle: str, step_s: float | None, log=print) -> dict:
    params = load_vehicle(vehicle)
    t0 = time.perf_counter()
    res = simulate_volt(params, load_cycle(cycle))
    log(f"simulated {cycle}: {time.perf_counter() - t0:.1f} s")
    tr = res.trace
    w = tr["engine_speed_radps"][:, 0]
    t = tr["engine_torque_nm"][:, 0]
    on = tr["engine_on"][:, 0].astype(bool)
    t0 = time.perf_counter()
    log("MVEM along the running stretches ...")
    c = transient_map_check(params, res, step_s=step_s)
    stretches = c["stretches"]
    log(f"MVEM along {len(stretches)} stretches: {time.perf_counter() - t0:.1f} s")
    rows = [{"start_s": a, "samples": b - a, "mvem_g": float(c["mvem_g"][k]),
             "map_g": float(c["map_g"][k])} for k, (a, b) in enumerate(stretches)]
    # each change alone, from steady state at its start point
    eng = params.engine
    if step_s is not None:
        eng = dataclasses.replace(eng, dynamics=dataclasses.replace(eng.dynamics,
                                                                    sim_step_s=step_s))
    pairs = np.array([(w[i - 1], t[i - 1], w[i], t[i]) for a, b in stretches
                      for i in range(a + 1, b)])
    t0 = time.perf_counter()
    alone = simulate_transient(eng, *pairs.T, ramp_time_s=res.dt_s).penalty_g
    log(f"MVEM of {len(pairs)} changes alone: {time.perf_counter() - t0:.1f} s")
    mvem, mapped = c["mvem_excess_g"], c["map_sum_g"]
    return {"vehicle": params.name, "cycle": cycle, "running_s": int(on.sum()),
            "mvem_excess_g": mvem, "map_sum_g": mapped,
            "mvem_changes_alone_g": float(alone.sum()),
            "ratio_map_over_mvem": mapped / mvem if mvem > 0 else float("nan"),
            "stretches": rows, "step_s": step_s or params.engine.dynamics.sim_step_s}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="volt")
    ap.add_argument("--cycle", default="udds")
    ap.add_argument("--step-s", type=float, default=None,
                    help="MVEM integration step (default: the engine's sim_step_s)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    out = check(a.vehicle, a.cycle, a.step_s, log=lambda s: print(s, file=sys.stderr))
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        for r in out["stretches"]:
            print(f"  stretch at {r['start_s']:5d} s, {r['samples']:4d} s: "
                  f"MVEM {r['mvem_g']:.3f} g, map {r['map_g']:.3f} g")
        print(f"{out['cycle']}: running {out['running_s']} s, MVEM excess "
              f"{out['mvem_excess_g']:.3f} g, map sum {out['map_sum_g']:.3f} g, "
              f"ratio map/MVEM {out['ratio_map_over_mvem']:.3f}; MVEM of each change "
              f"alone {out['mvem_changes_alone_g']:.3f} g")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
