"""Hide each effect of the library in synthetic logs and diagnose it: one table.

    python benchmarks/discrepancy_effects.py [--effects a,b] [--seed 11]

The same set-up as tests/discrepancy/test_diagnose.py: the model lacks the
effect, the logs (FTP-75 bag 1 = UDDS 0-505 s, with CAN sensor traits) come
from the model with it at its typical magnitude; Bolt logs at -8, 5, 20, 32 degC,
Volt logs at 10, 22, 30 degC; capacity fade on US06 x 4 and coolant heat loss
on all of UDDS (they need a large SOC swing / a warm engine). Prints, per
effect, what was named first, its fitted parameters against the hidden ones,
the held-out gap before and after (on the effect's gap signal) and the time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "discrepancy"))

from test_diagnose import CASES, SPECIAL, _gap, _run  # noqa: E402  (the tests' set-up)

from evgym.discrepancy.effects import get_effect  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--effects", default=None, help="comma list (default: all)")
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args()
    wanted = None if args.effects is None else set(args.effects.split(","))
    print("| vehicle | hidden effect | named first | fitted (hidden) | gap on | "
          "held-out gap before -> after | time [s] |")
    print("|---|---|---|---|---|---|---:|")
    for vehicle, name in CASES:
        if wanted is not None and name not in wanted:
            continue
        kw = SPECIAL.get(name, {})
        t0 = time.perf_counter()
        amb = {"bolt": (-8.0, 5.0, 20.0, 32.0), "volt": (10.0, 22.0, 30.0)}[vehicle]
        diag, hidden = _run(vehicle, [name], cycles=kw.get("cycles", ("udds[0:505]",)),
                            ambients=kw.get("ambients", amb), seed=args.seed)
        dt = time.perf_counter() - t0
        first = diag.selected[0] if diag.selected else None
        fitted = "-" if first is None else ", ".join(
            f"{k} {first.params[k]:.4g} ({v:.4g})" for k, v in hidden[name].items())
        before, after = _gap(diag, name)
        sig = get_effect(name).gap_signal
        pct = sig in ("energy", "battery energy", "fuel")
        fmt = (lambda x: f"{100 * x:.3f} %") if pct else (lambda x: f"{x:.4g}")
        print(f"| {vehicle} | {name} | {first.name if first else 'nothing'} | {fitted} | "
              f"{sig} | {fmt(before)} -> {fmt(after)} | {dt:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
