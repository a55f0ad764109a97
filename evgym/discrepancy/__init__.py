"""Discrepancy workflow: where the model and measured logs disagree, and why.

1. :mod:`~evgym.discrepancy.logs`: the measured-log schema (schema.py), loader,
   validation and resampling onto the model's step grid.
2. :mod:`~evgym.discrepancy.replay`: drive the model on each log's own speed,
   grade, ambient temperature and (where logged) controls, batched over
   parameter sets.
3. :mod:`~evgym.discrepancy.effects`: the library of named physical effects a
   model may be missing; add your own with :func:`register_effect`.
4. :mod:`~evgym.discrepancy.diagnose`: residuals, sensitivities, least-squares
   fits, BIC scores, forward selection, held-out gap.
5. :mod:`~evgym.discrepancy.report`: Markdown + PNG report.
6. :mod:`~evgym.discrepancy.synth`: synthetic logs from the model with hidden
   effects and CAN-logger sensor traits (:mod:`~evgym.discrepancy.sensors`).

Command line: ``evgym effects``, ``evgym synth-logs``, ``evgym diagnose``.
Nothing here is imported by the physics or the environments.
"""

from evgym.discrepancy.effects import (
    EFFECTS,
    Effect,
    EffectParam,
    apply_effects,
    effect_names,
    get_effect,
    register_effect,
    remove_effects,
    set_key,
)

__all__ = [
    "EFFECTS", "Effect", "EffectParam", "apply_effects", "effect_names", "get_effect",
    "register_effect", "remove_effects", "set_key", "diagnose", "load_log", "load_logs",
    "synth_logs", "write_report",
]


def __getattr__(name):  # the heavier modules load on first use
    if name == "diagnose":
        from evgym.discrepancy.diagnose import diagnose

        return diagnose
    if name in ("load_log", "load_logs"):
        from evgym.discrepancy import logs

        return getattr(logs, name)
    if name == "synth_logs":
        from evgym.discrepancy.synth import synth_logs

        return synth_logs
    if name == "write_report":
        from evgym.discrepancy.report import write_report

        return write_report
    raise AttributeError(f"module 'evgym.discrepancy' has no attribute {name!r}")
