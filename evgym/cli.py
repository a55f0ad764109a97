"""``evgym`` command line: the dispatcher of the subcommands.

Usage::

    evgym COMMAND [options]      (evgym --help lists the commands)

Each subcommand lives in its own module, ``evgym/commands/NAME.py`` (simulate,
range, cycles, benchmark, evaluate, train, sweep, platoon, effects, synth-logs,
diagnose, logs, validate): ``add_parser(subparsers)`` adds its parser,
``run(args)`` runs it. This module builds the parser from them, parses the
command line and turns what a command raises into the exit status.

Conventions:

- ``--json`` prints exactly one JSON object on stdout and nothing else; progress
  messages always go to stderr.
- Bad user input (an unknown vehicle or cycle, a malformed cycle file or
  vehicle YAML, a value out of range: the :mod:`evgym.errors` family, and a
  file that cannot be read or written) prints ``evgym: error: <message>`` on
  stderr and returns exit status 2, without a traceback (``--debug`` adds it).
- Any other exception is a bug in evgym, never dressed as the user's mistake:
  ``evgym: internal error ...`` with the traceback on stderr, exit status 3.
- An option value may start with a minus sign (``--ambient-c -5,10,25``), as
  well as be glued with ``=`` (``--ambient-c=-5,10,25``).
- Units are converted at the edge, in the commands: the library is SI (J, W,
  m/s); the CLI reports Wh, kWh, km, km/h.

Importing this module is cheap (standard library only); the command modules are
imported when the parser is built, and NumPy, the physics and matplotlib by the
command that needs them.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

from evgym.commands import PROG, UserError
from evgym.errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_USER, REPORT_TO, EvgymUserError
from evgym.tables import text_table

# UserError and text_table stay importable from here, where they were defined before
# they moved to evgym.commands and evgym.tables
__all__ = ["COMMANDS", "PROG", "UserError", "build_parser", "main", "text_table"]

# A value that starts with a minus sign but is not an option: a negative number or a
# comma list that starts with one (-5, -.5, -5e1, -5,10,25). argparse alone takes
# "-5,10" for an unknown option ("expected one argument").
_NEGATIVE_VALUE = re.compile(r"-\.?\d")


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors read ``evgym: error: ...`` after the usage line,
    and whose options that take one value accept one that starts with a minus sign
    (``--ambient-c -5,10``): see :meth:`glue_negative_values`."""

    def __init__(self, *args, **kwargs):
        # set before super().__init__, which adds -h through add_argument
        self._value_options: set[str] = set()  # option strings that take one value
        self._all_options: set[str] = set()
        self._commands: dict[str, _Parser] = {}  # sub-command name -> its parser
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D401 - argparse API
        self.print_usage(sys.stderr)
        self.exit(EXIT_USER, f"{PROG}: error: {message}\n")

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        self._all_options.update(action.option_strings)
        if action.option_strings and action.nargs is None:  # store / append: one value
            self._value_options.update(action.option_strings)
        return action

    def add_subparsers(self, **kwargs):
        action = super().add_subparsers(**kwargs)
        parser_of = action.add_parser

        def add_parser(name, **kw):
            p = parser_of(name, **kw)
            self._commands[name] = p
            for alias in kw.get("aliases", ()):
                self._commands[alias] = p
            return p

        action.add_parser = add_parser
        return action

    def _value_option(self, token: str) -> bool:
        """``token`` names an option that takes one value (exactly, or as the one
        option it abbreviates, as argparse allows)."""
        if token in self._value_options:
            return True
        if not token.startswith("--") or token in self._all_options:
            return False
        hits = [o for o in self._all_options if o.startswith(token)]
        return len(hits) == 1 and hits[0] in self._value_options

    def glue_negative_values(self, args: Sequence[str]) -> list[str]:
        """``--opt -5,10`` -> ``--opt=-5,10`` where ``--opt`` takes one value and the
        next token reads as a negative number or number list (not as an option of
        this parser); tokens after the sub-command follow its parser's options;
        nothing after ``--``."""
        out: list[str] = []
        parser, i, args = self, 0, list(args)
        while i < len(args):
            tok = args[i]
            if tok == "--":
                return out + args[i:]
            nxt = args[i + 1] if i + 1 < len(args) else None
            if (nxt is not None and parser._value_option(tok) and _NEGATIVE_VALUE.match(nxt)
                    and nxt not in parser._all_options):
                out.append(f"{tok}={nxt}")
                i += 2
                continue
            if tok in parser._commands:
                parser = parser._commands[tok]
            out.append(tok)
            i += 1
        return out

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else args
        return super().parse_known_args(self.glue_negative_values(args), namespace)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="evgym: vehicle energy simulation and benchmarks",
                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true",
                        help="print the traceback of user errors too (also after COMMAND)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    _add_commands(sub)
    for command in set(parser._commands.values()):
        # SUPPRESS: a sub-command without --debug keeps the top level's value
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                             help="print the traceback of user errors too")
    return parser


# The subcommands, in the order of `evgym --help`; each lives in its own module
# (evgym/commands/NAME.py, "-" read as "_") that exposes add_parser(subparsers) and
# run(args) -> int. Imported when the parser is built, so `import evgym.cli` stays light.
COMMANDS = ("simulate", "range", "cycles", "benchmark", "evaluate", "train", "sweep", "platoon",
            "effects", "synth-logs", "diagnose", "logs", "validate")


def _add_commands(sub) -> None:
    import importlib

    for name in COMMANDS:
        module = importlib.import_module(f"evgym.commands.{name.replace('-', '_')}")
        p = module.add_parser(sub)
        if p is not None and p.get_default("func") is None:
            p.set_defaults(func=module.run)


EPILOG = f"""\
exit status:
  0    success
  {EXIT_USER}    bad input (an argument, a vehicle YAML, a cycle or log file, a file that
       cannot be read or written): one line "{PROG}: error: ..." on stderr
  {EXIT_INTERNAL}    internal error (a bug in evgym): "{PROG}: internal error ..." and the
       traceback on stderr; please report it to {REPORT_TO}
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C)

option values may start with a minus sign: --ambient-c -5,10,25 (or --ambient-c=-5,10,25)
"""


def _os_error_message(exc: OSError) -> str:
    """``PATH: reason`` for an error the OS raised about a file, else the message."""
    if exc.filename is None or not exc.strerror:
        return str(exc) or type(exc).__name__
    target = f" -> {exc.filename2}" if exc.filename2 is not None else ""
    return f"{exc.filename}{target}: {exc.strerror}"


def _report_internal_error(exc: BaseException) -> int:
    import traceback

    traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    print(f"{PROG}: internal error (a bug in evgym, not in your input), please report it "
          f"to {REPORT_TO} with the command and the traceback above: {detail}",
          file=sys.stderr)
    return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``evgym``; returns the exit status (see ``EPILOG``).

    User errors (the :class:`evgym.errors.EvgymUserError` family, and
    :class:`OSError` from a file) print one line; anything else is an internal
    error, printed with its traceback. ``--debug`` prints the traceback of user
    errors too.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else EXIT_USER
    debug = getattr(args, "debug", False)
    try:
        return args.func(args)
    except BrokenPipeError:  # the reader stopped early (`evgym ... | head`): not an error
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)  # no second error at interpreter exit
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (EvgymUserError, OSError) as exc:
        if debug:
            import traceback

            traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
        msg = (_os_error_message(exc) if isinstance(exc, OSError)
               else str(exc) or type(exc).__name__)
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return EXIT_USER
    except Exception as exc:  # a bug: never reported as the user's mistake
        return _report_internal_error(exc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
