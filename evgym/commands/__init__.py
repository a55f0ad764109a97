"""CLI subcommands that live in their own modules: add_parser(subparsers), run(args)."""

import contextlib
import math

from evgym.errors import EvgymUserError


def read_logs_arg(logs_arg, log_format: str | None):
    """The logs named by a command's ``--logs`` (repeatable, comma lists, files or
    folders), read through ``--log-format`` where one is given: (paths, logs)."""
    from pathlib import Path

    paths = [s.strip() for item in logs_arg for s in item.split(",") if s.strip()]
    if not paths:
        raise EvgymUserError(f"--logs {','.join(logs_arg)!r} names no log file or folder")
    for p in paths:
        if not Path(p).exists():
            raise FileNotFoundError(f"--logs {p}: no such log file or folder")
    if log_format:
        from evgym.discrepancy.log_formats import load_foreign_logs

        return paths, load_foreign_logs(paths, log_format)
    from evgym.discrepancy.logs import load_logs

    return paths, load_logs(paths)


def json_safe(x):
    """JSON-safe copy: non-finite floats become None (JSON has no NaN or inf)."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def int_arg(minimum: int, what: str | None = None):
    """argparse ``type=``: an integer >= ``minimum``, with a clear message otherwise."""
    import argparse

    desc = what or ("a positive integer" if minimum == 1 else f"an integer >= {minimum}")

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {desc}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be {desc}, got {text!r}")
        return value

    return parse


def float_arg(lo: float | None, hi: float | None, what: str, *, open_lo: bool = False):
    """argparse ``type=``: a finite number in [lo, hi] (``open_lo``: > lo)."""
    import argparse

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
        ok = math.isfinite(value) and (lo is None or (value > lo if open_lo else value >= lo))
        ok = ok and (hi is None or value <= hi)
        if not ok:
            span = (f"in [{lo:g}, {hi:g}]" if lo is not None and hi is not None
                    else f"{'>' if open_lo else '>='} {lo:g}")
            raise argparse.ArgumentTypeError(f"must be {what} {span}, got {text!r}")
        return value

    return parse


def ambient_arg():
    """argparse ``type=`` of every command's ``--ambient-c``: degC within the envs'
    operating range (:data:`evgym.cycles.cycle.AMBIENT_RANGE_C`, -40..55 degC, the
    range the models are offered for, as in cycle files), so that simulate, evaluate
    and platoon accept the same temperatures."""
    from evgym.cycles.cycle import AMBIENT_RANGE_C

    return float_arg(*AMBIENT_RANGE_C, "an ambient temperature in degC")


@contextlib.contextmanager
def agent_spec_errors(flag: str):
    """Report the agents layer's check of an agent spec as a user error.

    The agents package (``agents.protocol.agent_info``, ``agents.harness.check_agents``,
    ``agents.platoon`` policy loading) raises plain ``ValueError`` for an unknown
    agent, one that does not drive the vehicle or a policy that does not fit the
    env: the user's ``flag`` was wrong. Wrap only those checks, never a run, so
    that a bug elsewhere stays an internal error.
    """
    try:
        yield
    except EvgymUserError:
        raise
    except ValueError as exc:
        raise EvgymUserError(f"{flag}: {exc}") from exc
