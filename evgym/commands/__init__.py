"""The ``evgym`` subcommands, one module each: ``add_parser(subparsers)`` adds the
command's parser (and sets its ``func``), ``run(args)`` runs it and returns the exit
status. This package holds what several of them share; importing it is cheap
(standard library only, the rest is imported by the function that needs it), so
that ``import evgym.cli`` stays light.
"""

import contextlib
import json
import math
import sys

from evgym.errors import EvgymUserError

PROG = "evgym"


class UserError(EvgymUserError):
    """A problem with what the user asked for; reported as ``evgym: error: ...``."""


def progress(message: str) -> None:
    """A progress message: stderr, so that stdout holds only the result."""
    print(message, file=sys.stderr, flush=True)


def json_ready(obj):
    """Plain JSON types; NumPy scalars converted, non-finite floats -> null."""
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, int):
        return obj
    if hasattr(obj, "item"):  # NumPy scalar / 0-d array
        return json_ready(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return str(obj)


def print_json(obj) -> None:
    """``--json``: exactly one JSON object on stdout."""
    sys.stdout.write(json.dumps(json_ready(obj), indent=2, allow_nan=False) + "\n")


def clean(x: float, tol: float = 1e-9) -> float:
    """Round float noise (-1e-15) to 0 for display."""
    return 0.0 if abs(x) < tol else x


def fmt(value, spec: str = ".2f") -> str:
    """A table cell: ``value`` formatted with ``spec``; "-" for None and non-finite."""
    if value is None:
        return "-"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return format(value, spec)
    return str(value)


def add_model_and_logs_options(p) -> None:
    """``--vehicle``/``--config`` (the model) and ``--logs``/``--log-format`` (what it is
    compared with), as the commands that read measured logs take them; the logs are read
    by :func:`read_logs_arg`."""
    p.add_argument("--vehicle", default=None, metavar="NAME", help="bundled vehicle model")
    p.add_argument("--config", default=None, metavar="YAML", help="vehicle YAML instead")
    p.add_argument("--logs", action="append", required=True, metavar="PATHS",
                   help="log files or folders (repeatable or comma separated)")
    p.add_argument("--log-format", default=None, metavar="NAME|YAML",
                   help="read the logs as this logger's export (a bundled log format or a "
                        "format YAML; see evgym logs formats) instead of schema logs")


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
