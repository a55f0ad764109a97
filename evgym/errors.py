"""The user-error family of evgym: errors that mean "what you gave is wrong".

Every error that a user's input causes (a vehicle YAML, a drive-cycle CSV, a
measured log, a command-line argument, a value passed to a function) derives
from :class:`EvgymUserError`:

- :class:`evgym.config.ConfigError`: a configuration file or mapping;
- :class:`evgym.cycles.cycle.CycleFormatError`: a drive cycle;
- :class:`evgym.discrepancy.logs.LogFormatError`: a measured log;
- :class:`evgym.commands.UserError` (also `evgym.cli.UserError`): a command-line request;
- :class:`EvgymUserError` itself for any other bad value (an unknown cycle
  name, an effect outside its bounds, ...).

``evgym`` (the CLI) reports these as one line, ``evgym: error: <message>``,
with exit status 2; any other exception is a bug in evgym and is reported as an
internal error with its traceback (exit status :data:`EXIT_INTERNAL`).

:class:`EvgymUserError` is a :class:`ValueError`, so code that catches
``ValueError`` (as it did before this family existed) keeps working.

This module imports nothing beyond the standard library, so that any module
(the config loader, the CLI) can import it cheaply.
"""

from __future__ import annotations

# Exit statuses of ``evgym`` (documented in ``evgym --help``).
EXIT_OK = 0
EXIT_USER = 2  # bad input: the message says what and where (argparse uses 2 too)
EXIT_INTERNAL = 3  # a bug in evgym: reported with its traceback
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)

# Where an internal error is to be reported (pyproject.toml names no URL).
REPORT_TO = "the evgym issue tracker"


class EvgymUserError(ValueError):
    """Bad input from the user (a file, an argument, a value); the message says
    what is wrong and where. Base class of evgym's user-error family."""
