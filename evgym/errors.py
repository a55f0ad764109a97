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

Errors about a place in a file or table (a cycle, a log) are
:class:`LocatedError`: the message starts with the file, row and column
(:func:`location_prefix`), and :class:`Where` names the samples of one table.

``evgym`` (the CLI) reports these as one line, ``evgym: error: <message>``,
with exit status 2; any other exception is a bug in evgym and is reported as an
internal error with its traceback (exit status :data:`EXIT_INTERNAL`).

:class:`EvgymUserError` is a :class:`ValueError`, so code that catches
``ValueError`` (as it did before this family existed) keeps working.

This module imports nothing beyond the standard library, so that any module
(the config loader, the CLI) can import it cheaply.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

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


# --------------------------------------------------------------------------- located errors


def _plural(word: str) -> str:
    return {"row": "rows", "row index": "row indices", "index": "indices"}.get(word, word)


def location_prefix(file: str, *, row: int | None = None, row_end: int | None = None,
                    index: int | None = None, column: str | None = None,
                    row_word: str = "row") -> str:
    """The ``"file: row 3, column 'x': "`` prefix of a located error message: the
    file, then the row (``rows 3-9`` for a range; ``row_word`` names what the
    number counts: ``"row"``, ``"row index"``, ``"index"``), the array index and
    the column, where these apply."""
    parts = []
    if row is not None:
        if row_end is not None and row_end != row:
            parts.append(f"{_plural(row_word)} {row}-{row_end}")
        else:
            parts.append(f"{row_word} {row}")
    if index is not None:
        parts.append(f"index {index}")
    if column is not None:
        parts.append(f"column {column!r}")
    where = ", ".join(parts)
    return f"{file}: {where}: " if where else f"{file}: "


class LocatedError(EvgymUserError):
    """A user error at a place in a file, table or arrays (drive cycles, logs).

    The message starts with :func:`location_prefix`; the parts are also attributes:
    ``file``, ``row`` (first row), ``row_end`` (last row of a range, else ``None``),
    ``index`` (array index), ``column`` and ``reason`` (the message without the
    location). A subclass names its ``default_file`` (arrays in memory).
    """

    default_file = "<input>"

    def __init__(self, message: str, *, file: str | None = None, row: int | None = None,
                 column: str | None = None, row_end: int | None = None,
                 index: int | None = None, row_word: str = "row") -> None:
        self.file = type(self).default_file if file is None else file
        self.row = row
        self.row_end = row_end
        self.index = index
        self.column = column
        self.reason = message
        super().__init__(location_prefix(self.file, row=row, row_end=row_end, index=index,
                                         column=column, row_word=row_word) + message)


@dataclass(frozen=True)
class Where:
    """How to name the samples of one table in error messages: the file, the
    location of each sample (``rows``: its row number, counted as ``row_word``
    says; ``None``: the array index), the column names as the user wrote them,
    and where the header and the metadata entries are. Subclasses set
    ``error_class``, the :class:`LocatedError` they raise."""

    file: str
    rows: Sequence[int] | None = None  # location number of each sample; None: its index
    row_word: str = "row"  # "row" (file line), "row index" (Parquet), "index" (arrays)
    header_row: int | None = None  # the header line of a CSV file
    meta_rows: Mapping[str, int] = field(default_factory=dict)  # metadata key -> its line
    columns: Mapping[str, str] | None = None  # field -> column name in the file

    error_class = LocatedError

    def column(self, name: str) -> str:
        """Name of field ``name`` as the user wrote it."""
        return (self.columns or {}).get(name, name)

    def at(self, message: str, column: str | None = None, i: int | None = None,
           j: int | None = None) -> LocatedError:
        """Error about sample ``i`` (to ``j``, inclusive) of ``column``."""
        col = None if column is None else self.column(column)
        if i is not None and self.rows is None:
            return self.error_class(message, file=self.file, index=int(i), column=col)
        row = None if i is None else int(self.rows[i])
        row_end = None if j is None else int(self.rows[j])
        return self.error_class(message, file=self.file, row=row, column=col, row_end=row_end,
                                row_word=self.row_word)

    def header(self, message: str, column: str | None = None) -> LocatedError:
        """Error about the column names (the header line, for CSV)."""
        return self.error_class(message, file=self.file, row=self.header_row, column=column)

    def meta(self, message: str, key: str | None = None) -> LocatedError:
        """Error about a metadata entry (its comment line, for CSV)."""
        row = self.meta_rows.get(key) if key is not None else None
        return self.error_class(message, file=self.file, row=row)
