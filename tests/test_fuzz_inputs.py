"""Hypothesis fuzzing of the three user-input families (issue 26).

Vehicle YAML (``load_vehicle``, what ``--vehicle path.yaml`` calls), drive-cycle
CSV (``load_cycle``, what ``--cycle PATH`` calls) and measured logs in CSV and
Parquet (``load_log``, what ``diagnose --logs`` calls). Each test writes a
malformed variant of a valid input to a temporary file and loads it. The
property, for every input:

- it loads (it was valid after all), or raises that family's typed error
  (:class:`ConfigError`, :class:`CycleFormatError`, :class:`LogFormatError`)
  whose message starts with (YAML: contains) the file and names the place
  (a key, a line or byte for YAML; a row or column for tables);
- no other exception escapes (hypothesis reports any that does);
- the file's bytes are the same after loading as before.

Every escape the fuzzer found is kept as an ``@example`` next to its test.
``EVGYM_FUZZ_EXAMPLES`` sets the examples per test (default 120, about 40 s
for the file on one core).
Temporary folders are made inside the test (not pytest's function-scoped
``tmp_path``), so no health check needs suppressing.
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import example, given, settings
from hypothesis import strategies as st

from evgym.config import ConfigError, configs_dir
from evgym.cycles import CycleFormatError, DriveCycle, load_cycle
from evgym.discrepancy.logs import LogFormatError, MeasuredLog, load_log
from evgym.vehicles.loader import load_vehicle

# EVGYM_FUZZ_EXAMPLES=2000 for a longer hunt than the suite's (each test ~2-13 s at 120)
FUZZ = settings(max_examples=int(os.environ.get("EVGYM_FUZZ_EXAMPLES", "120")), deadline=None)
VEHICLES = configs_dir() / "vehicles"


# --------------------------------------------------------------------------- helpers


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@contextlib.contextmanager
def _scratch():
    with tempfile.TemporaryDirectory(prefix="evgym-fuzz-") as folder:
        yield Path(folder)


def _load_or_typed_error(load: Callable, path: Path, error: type[Exception],
                         also: tuple[Path, ...] = ()):
    """``load(path)``: the result or the typed error; never another exception.

    The bytes of ``path`` (and of ``also``) must be unchanged afterwards.
    """
    files = (path, *also)
    before = [_digest(p) for p in files]
    outcome: object
    try:
        outcome = load(path)
    except error as exc:
        outcome = exc
    assert [_digest(p) for p in files] == before, "the loader modified its input file"
    return outcome


def _check_table_error(exc: CycleFormatError | LogFormatError, path: Path) -> None:
    """A table error starts with the file and names a row or a column."""
    message = str(exc)
    assert message.startswith(f"{path}: "), message
    assert exc.file == str(path)
    assert exc.row is not None or exc.column is not None, f"names no row or column: {message}"


# Values that go where a number, a list or a mapping is expected.
BAD_VALUES = st.one_of(
    st.sampled_from([
        math.nan, math.inf, -math.inf, -1.0, -1e308, 1e308, 10**400, -(10**400), 0, -0.0,
        1e-320, "abc", "1.5", "", "nan", None, True, False, [], [[1.0, 2.0]], [None], {},
        {"x": 1}, {"peak_power_w": 1.0}, [1.0, "a"], "bolt", "volt", "bev",
    ]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.text(max_size=6),
    st.lists(st.floats(allow_nan=True), max_size=4),
)


# --------------------------------------------------------------------------- vehicle YAML


def _bundled_mapping(name: str) -> dict:
    return yaml.safe_load((VEHICLES / f"{name}.yaml").read_text(encoding="utf-8"))


BUNDLED = {p.stem: _bundled_mapping(p.stem) for p in sorted(VEHICLES.glob("*.yaml"))}


def _key_paths(node, prefix=()):
    """Every key path (mapping keys and list indices) in ``node``."""
    if isinstance(node, dict):
        items = node.items()
    elif isinstance(node, list):
        items = enumerate(node)
    else:
        return []
    paths = []
    for key, value in items:
        paths.append((*prefix, key))
        paths += _key_paths(value, (*prefix, key))
    return paths


PATHS = {name: _key_paths(data) for name, data in BUNDLED.items()}


def _typo(key) -> st.SearchStrategy:
    text = str(key)
    options = [text + "x", text[:-1], text.upper(), text.replace("_", "-"), f" {text}",
               text[1:2] + text[:1] + text[2:], 1, None, True, "", "type"]
    return st.sampled_from(options)


def _mutation(name: str) -> st.SearchStrategy:
    paths = st.sampled_from(PATHS[name])
    return st.one_of(
        st.tuples(st.just("drop"), paths),
        paths.flatmap(lambda p: st.tuples(st.just("rename"), st.just(p), _typo(p[-1]))),
        st.tuples(st.just("set"), paths, BAD_VALUES),
    )


YAML_CASES = st.sampled_from(sorted(BUNDLED)).flatmap(
    lambda name: st.tuples(st.just(name), st.lists(_mutation(name), min_size=1, max_size=3)))


def _apply(data, mutation):
    """Apply one (op, path, ...) to a deep copy of ``data``; a path gone by now is skipped."""
    op, path, *arg = mutation
    node = data
    for key in path[:-1]:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            return
    last = path[-1]
    if isinstance(node, dict) and last in node:
        if op == "drop":
            del node[last]
        elif op == "rename":
            node[arg[0]] = node.pop(last)
        else:
            node[last] = arg[0]
    elif isinstance(node, list) and isinstance(last, int) and last < len(node):
        if op == "drop":
            del node[last]
        elif op == "set":
            node[last] = arg[0]


def _write_vehicle(folder: Path, name: str, body: bytes) -> tuple[Path, tuple[Path, ...]]:
    """Write ``body`` as the vehicle file; a variant gets a pristine copy of its parent."""
    also = []
    parent = BUNDLED[name].get("extends")
    if isinstance(parent, str):
        copy_path = folder / parent
        copy_path.write_bytes((VEHICLES / parent).read_bytes())
        also.append(copy_path)
    path = folder / f"fuzzed_{name}.yaml"
    path.write_bytes(body)
    return path, tuple(also)


def _check_vehicle(folder: Path, name: str, body: bytes) -> None:
    path, also = _write_vehicle(folder, name, body)
    outcome = _load_or_typed_error(load_vehicle, path, ConfigError, also)
    if isinstance(outcome, ConfigError):
        message = str(outcome)
        assert str(path) in message, message
        # the place: a key, a dotted key path (cross-field checks), a YAML line, a byte
        # offset, the top level, or, nested beyond the recursion limit, the whole document
        rest = message.replace(str(path), "")
        dotted = r"\b[a-z_][a-z0-9_]*\.[a-z_][a-z0-9_]*\b"
        assert re.search(rf"key '|{dotted}|line \d+|byte \d+|top level|nested too deeply",
                         rest), message


@FUZZ
@given(case=YAML_CASES)
# cross-field checks of VoltParams name their keys as dotted paths
@example(case=("volt_gen2", [("set", ("charge_sustaining", "target_soc"), 0.02)]))
@example(case=("volt_gen2", [("set", ("engine", "inertia_kgm2"), 0.3)]))
@example(case=("bolt_2speed", [("set", ("gearbox", "ratios"), [])]))
def test_fuzzed_vehicle_yaml_loads_or_raises_config_error(case):
    name, mutations = case
    data = yaml.safe_load(yaml.safe_dump(BUNDLED[name]))
    for mutation in mutations:
        _apply(data, mutation)
    try:
        body = yaml.safe_dump(data, sort_keys=False, allow_unicode=True).encode("utf-8")
    except yaml.YAMLError:  # pragma: no cover - safe_dump takes every value drawn here
        pytest.fail(f"strategy drew a value YAML cannot write: {mutations}")
    with _scratch() as folder:
        _check_vehicle(folder, name, body)


RAW_INSERTS = st.sampled_from([
    b": ", b"{", b"[", b"]", b"\t", b"'", b'"', b"&a ", b"*a", b"!!python/object:os.system ",
    b"%YAML 1.1\n", b"\n- ", b"\n  ", b"\x00", b"? ", b"---\n", b"...\n", b"\xff", b"\xc3\x28",
    b"\xef\xbb\xbf", b"\r", b"#", b"|\n", b"<<: *a\n", b"!!binary ", b"\n\xe2\x80\xa8",
])
RAW_BODIES = st.sampled_from([
    b"", b"\xef\xbb\xbf", b"   \n", b"[1, 2]", b"null", b"- a", b"a: b: c", b"type: bev",
    b"type: volt\n", b"42", b"\xff\xfe", b"type: bev\nextends: [1]\n", b"extends: bolt\n",
    b"extends: nowhere.yaml\n", b"extends: fuzzed_bolt.yaml\n",
])


@FUZZ
@given(name=st.sampled_from(sorted(BUNDLED)),
       edit=st.one_of(
           st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
           st.tuples(st.just("insert"), st.floats(0.0, 1.0), RAW_INSERTS),
           st.tuples(st.just("replace"), RAW_BODIES),
           st.tuples(st.just("utf16"))))
@example(name="bolt", edit=("replace", b"extends: fuzzed_bolt.yaml\n"))
@example(name="bolt", edit=("insert", 0.5, b"\xff"))
@example(name="bolt", edit=("replace", b""))
def test_fuzzed_vehicle_yaml_bytes_load_or_raise_config_error(name, edit):
    text = (VEHICLES / f"{name}.yaml").read_bytes()
    if edit[0] == "truncate":
        body = text[: int(edit[1] * len(text))]
    elif edit[0] == "insert":
        i = int(edit[1] * len(text))
        body = text[:i] + edit[2] + text[i:]
    elif edit[0] == "replace":
        body = edit[1]
    else:
        body = b"\xff\xfe" + text.decode("utf-8").encode("utf-16-le")
    with _scratch() as folder:
        _check_vehicle(folder, name, body)


# --------------------------------------------------------------------------- tables


def _fmt(x: float) -> str:
    return repr(float(x))


@st.composite
def _series(draw, n: int, lo: float, hi: float) -> list[float]:
    return draw(st.lists(st.floats(lo, hi), min_size=n, max_size=n))


@st.composite
def _times(draw, n: int) -> list[float]:
    start = draw(st.sampled_from([0.0, 0.0, 5.0, 1e6]))
    steps = draw(st.lists(st.sampled_from([0.1, 0.5, 1.0, 1.0, 2.0]), min_size=n, max_size=n))
    return list(start + np.cumsum([0.0, *steps[1:]])) if n else []


HUGE_FIELD = "x" * 140_000  # beyond the csv module's field limit (131072)
BAD_CELLS = st.sampled_from([
    "", " ", "abc", "nan", "NaN", "inf", "-inf", "-1", "-0", "1e309", "1e300", "-1e300",
    "0x10", "1,5", "1_000", "\uff11", '"', "\x00", "1e-400", "'3'", "3 4", "True", "#",
])


def _table_mutation(n_cols: int) -> st.SearchStrategy:
    row = st.integers(0, 40)
    col = st.integers(0, max(n_cols - 1, 0))
    return st.one_of(
        st.tuples(st.just("cell"), row, col, BAD_CELLS),
        st.tuples(st.just("dup_time"), row),
        st.tuples(st.just("swap_rows"), row),
        st.tuples(st.just("negate"), row, col),
        st.tuples(st.just("huge"), row, col, st.sampled_from(
            ["1e300", "1e30", "-1e30", "1e7", "1e12"])),
        st.tuples(st.just("drop_col"), col),
        st.tuples(st.just("rename_col"), col, st.sampled_from(
            ["x", "", " ", "Time_S", "speed", "speed_kmh", "grade", "TIME_S", "time_s",
             "speed_kph", "cycSecs", "altitude_ft", "soc_pct", "mode", "\ufefftime_s",
             HUGE_FIELD])),
        st.tuples(st.just("dup_col"), col),
        st.tuples(st.just("drop_cell"), row),
        st.tuples(st.just("extra_cell"), row, BAD_CELLS),
        st.tuples(st.just("keep_rows"), st.integers(0, 2)),
        st.tuples(st.just("delimiter"), st.sampled_from([";", "\t", " ", "|"])),
        st.tuples(st.just("bom")),
        st.tuples(st.just("crlf")),
        st.tuples(st.just("blank_lines")),
        st.tuples(st.just("bytes"), st.floats(0.0, 1.0), st.sampled_from(
            [b"\xff", b"\xc3\x28", b"\x00", b'"', b"\r", b"\n", b"\xef\xbb\xbf"])),
        st.tuples(st.just("utf16")),
        st.tuples(st.just("empty")),
    )


def _mutate_table(header: list[str], rows: list[list[str]], mutations) -> bytes:
    """Apply the mutations to a header and rows of text cells; return the file bytes."""
    header, rows = list(header), [list(r) for r in rows]
    sep, eol, prefix, byte_edits, blank, utf16, empty = ",", "\n", "", [], False, False, False
    for m in mutations:
        op = m[0]
        if op in ("cell", "negate", "huge") and rows and header:
            r, c = m[1] % len(rows), m[2] % len(header)
            if c < len(rows[r]):
                if op == "cell":
                    rows[r][c] = m[3]
                elif op == "negate":
                    rows[r][c] = "-" + rows[r][c].lstrip("-")
                else:
                    rows[r][c] = m[3]
        elif op == "dup_time" and len(rows) >= 2:
            r = 1 + m[1] % (len(rows) - 1)
            rows[r][0] = rows[r - 1][0]
        elif op == "swap_rows" and len(rows) >= 2:
            r = m[1] % (len(rows) - 1)
            rows[r], rows[r + 1] = rows[r + 1], rows[r]
        elif op == "drop_col" and header:
            c = m[1] % len(header)
            del header[c]
            for row in rows:
                if c < len(row):
                    del row[c]
        elif op == "rename_col" and header:
            header[m[1] % len(header)] = m[2]
        elif op == "dup_col" and header:
            c = m[1] % len(header)
            header.append(header[c])
            for row in rows:
                row.append(row[c] if c < len(row) else "")
        elif op == "drop_cell" and rows:
            rows[m[1] % len(rows)] = rows[m[1] % len(rows)][:-1]
        elif op == "extra_cell" and rows:
            rows[m[1] % len(rows)].append(m[2])
        elif op == "keep_rows":
            rows = rows[: m[1]]
        elif op == "delimiter":
            sep = m[1]
        elif op == "bom":
            prefix = "\ufeff"
        elif op == "crlf":
            eol = "\r\n"
        elif op == "blank_lines":
            blank = True
        elif op == "bytes":
            byte_edits.append((m[1], m[2]))
        elif op == "utf16":
            utf16 = True
        elif op == "empty":
            empty = True
    lines = [sep.join(header)] + [sep.join(r) for r in rows]
    if blank:
        lines = [line for pair in zip(lines, [""] * len(lines), strict=True) for line in pair]
    text = prefix + eol.join(lines) + eol
    body = text.encode("utf-16") if utf16 else text.encode("utf-8")
    for where, chunk in byte_edits:
        i = int(where * len(body))
        body = body[:i] + chunk + body[i:]
    return b"" if empty else body


# --------------------------------------------------------------------------- drive cycles


@st.composite
def cycle_tables(draw) -> tuple[list[str], list[list[str]]]:
    """A valid drive-cycle table, evgym or FASTSim format, as header and text rows."""
    n = draw(st.integers(0, 12))
    time = draw(_times(n))
    speed = draw(_series(n, 0.0, 40.0))
    if draw(st.booleans()):
        header = ["cycSecs", "cycMps"]
        columns = [time, speed]
        if draw(st.booleans()):
            header.append("cycGrade")
            columns.append(draw(_series(n, -0.1, 0.1)))
    else:
        unit = draw(st.sampled_from(["speed_kph", "speed_mph", "speed_mps"]))
        header, columns = ["time_s", unit], [time, speed]
        road = draw(st.sampled_from([None, "grade_pct", "altitude_m"]))
        if road == "grade_pct":
            header.append(road)
            columns.append(draw(_series(n, -8.0, 8.0)))
        elif road == "altitude_m":
            header.append(road)
            columns.append(draw(_series(n, -20.0, 3000.0)))
        if draw(st.booleans()):
            header.append("ambient_c")
            columns.append(draw(_series(n, -30.0, 40.0)))
        if draw(st.booleans()):
            header.append("note")
            columns.append(["x"] * n)
    rows = [[c if isinstance(c, str) else _fmt(c) for c in cells]
            for cells in zip(*columns, strict=True)] if n else []
    return header, rows


CYCLE_CASES = cycle_tables().flatmap(
    lambda t: st.tuples(st.just(t), st.lists(_table_mutation(len(t[0])), max_size=3)))


def _check_cycle(body: bytes, dt_s: float | None) -> None:
    with _scratch() as folder:
        path = folder / "fuzzed_cycle.csv"
        path.write_bytes(body)
        outcome = _load_or_typed_error(lambda p: load_cycle(p, dt_s=dt_s), path, ValueError)
        if isinstance(outcome, ValueError) and not isinstance(outcome, CycleFormatError):
            # the one documented argument error of resample: a cycle shorter than --dt
            assert dt_s is not None and re.match(r"dt_s=\S+ is longer than the cycle",
                                                 str(outcome)), repr(outcome)
        elif isinstance(outcome, CycleFormatError):
            _check_table_error(outcome, path)
        else:
            assert isinstance(outcome, DriveCycle)
            assert np.all(np.diff(outcome.time_s) > 0.0)
            assert np.all(np.isfinite(outcome.speed_mps)) and np.all(outcome.speed_mps >= 0.0)
            assert np.all(np.isfinite(outcome.grade))


ALTITUDE_TABLE = (["time_s", "speed_kph", "altitude_m"],
                  [["0.0", "10.0", "100.0"], ["1.0", "10.0", "101.0"], ["2.0", "10.0", "102.0"]])


@FUZZ
@given(case=CYCLE_CASES, dt_s=st.sampled_from([None, None, 1.0, 0.1]))  # --dt
@example(case=((["cycSecs", "cycMps"], []), [("utf16",)]), dt_s=None)  # named no row
# a huge last time: numpy's "Maximum allowed size exceeded" from the 1 s altitude grid
# and from resample (1e9 instead of 1e30: gigabytes allocated, or killed for memory)
@example(case=(ALTITUDE_TABLE, [("huge", 2, 0, "1e30")]), dt_s=None)
@example(case=((["time_s", "speed_kph"], [r[:2] for r in ALTITUDE_TABLE[1]]),
               [("huge", 2, 0, "1e30")]), dt_s=1.0)
def test_fuzzed_cycle_csv_loads_or_raises_cycle_format_error(case, dt_s):
    (header, rows), mutations = case
    _check_cycle(_mutate_table(header, rows, mutations), dt_s)


# --------------------------------------------------------------------------- measured logs


@st.composite
def log_tables(draw) -> tuple[list[str], list[list[str]], list[str]]:
    """A valid measured-log table (multi-rate: some cells empty) and its metadata lines."""
    n = draw(st.integers(0, 10))
    time = draw(_times(n))
    unit = draw(st.sampled_from(["speed_kph", "speed_mph", "speed_mps"]))
    header, columns = ["time_s", unit], [time, draw(_series(n, 0.0, 40.0))]
    optional = {
        "soc_pct": (20.0, 90.0), "ambient_c": (-20.0, 40.0), "batt_current_a": (-200.0, 300.0),
        "batt_voltage_v": (300.0, 400.0), "coolant_c": (20.0, 100.0), "mode": None,
        "gear": None, "grade_pct": (-5.0, 5.0), "altitude_m": (0.0, 500.0),
        "batt_temp_c": (10.0, 40.0),
    }
    chosen = draw(st.lists(st.sampled_from(sorted(optional)), unique=True, max_size=4))
    if "grade_pct" in chosen and "altitude_m" in chosen:
        chosen.remove("altitude_m")
    for col in chosen:
        bounds = optional[col]
        if bounds is None:
            values = [float(v) for v in draw(st.lists(st.integers(0, 2), min_size=n, max_size=n))]
        else:
            values = draw(_series(n, *bounds))
        header.append(col)
        # multi-rate: every other sample of a non-time signal may be missing (a gap < 5 s)
        sparse = draw(st.booleans()) and col not in ("altitude_m",)
        columns.append(["" if sparse and i % 2 else v for i, v in enumerate(values)])
    if draw(st.booleans()):
        header.append("event")
        columns.append(["e"] * n)
    rows = [[c if isinstance(c, str) else _fmt(c) for c in cells]
            for cells in zip(*columns, strict=True)] if n else []
    meta = draw(st.lists(st.sampled_from([
        "name: drive", "vehicle: volt", "ambient_c: 20", "offsets_s: {soc_pct: 0.5}",
        "notes: fine",
    ]), unique=True, max_size=3))
    return header, rows, meta


BAD_META = st.sampled_from([
    "ambient_c: abc", "ambient_c: .nan", "ambient_c: 1e400", "ambient_c: [1]", "ambient_c: 400",
    "ambient_c: true", "offsets_s: 5", "offsets_s: {bogus: 1}", "offsets_s: {soc_pct: x}",
    "offsets_s: {soc_pct: .inf}", "offsets_s: {soc_pct: 1e308}", "offsets_s: {time_s: 1}",
    "offsets_s: {speed_kph: 1e300}", "offsets_s: {speed_kph: -1e16}",
    "offsets_s: {soc: 1, soc_pct: 2}", ": : {", "- a list", "[1, 2]", "name: [1, 2]",
    "name: {a: 1}", "name: 12", "name: null", "offsets_s: [1, 2]", "\tbad: indent", "'",
    "offsets_s: {null: 1}", "offsets_s: {1: 1}",
])


LOG_CASES = log_tables().flatmap(lambda t: st.tuples(
    st.just(t), st.lists(_table_mutation(len(t[0])), max_size=3),
    st.lists(BAD_META, max_size=2)))


def _log_csv_body(header, rows, meta, mutations, bad_meta) -> bytes:
    table = _mutate_table(header, rows, mutations)
    comments = "".join(f"# {line}\n" for line in [*meta, *bad_meta]).encode("utf-8")
    return comments + table


def _check_log_file(path: Path) -> None:
    outcome = _load_or_typed_error(load_log, path, LogFormatError)
    if isinstance(outcome, LogFormatError):
        message = str(outcome)
        assert message.startswith(f"{path}: "), message
        assert outcome.file == str(path)
        if path.suffix == ".parquet":
            # no header line: the place is a column, the column set, or the schema
            # metadata; a file pyarrow cannot open at all has no place inside it
            assert (outcome.row is not None or outcome.column is not None
                    or re.search(r"column|metadata|cannot read Parquet file",
                                 outcome.reason)), message
        elif not outcome.reason.startswith("not a valid gzip file"):
            assert outcome.row is not None or outcome.column is not None, message
    else:
        assert isinstance(outcome, MeasuredLog)
        for key in outcome.signals:
            assert np.all(np.isfinite(outcome.values[key])), key
            assert np.all(np.diff(outcome.times[key]) > 0.0), key


# How a CSV log is stored: plain, gzip, or gzip with bytes flipped at a position.
PACKING = st.one_of(st.just(("csv",)), st.just(("gz",)),
                    st.tuples(st.just("gz"), st.floats(0.0, 1.0)))


@FUZZ
@given(case=LOG_CASES, packing=PACKING)
# offsets_s that round the time stamps together, or beyond float range: bare ValueError
@example(case=((["time_s", "speed_kph"], [["0.0", "1.0"], ["1e-300", "2.0"]], []), [],
               ["offsets_s: {speed_kph: 1e300}"]), packing=("csv",))
@example(case=((["time_s", "speed_kph"], [["0.0", "1.0"], ["1.0", "2.0"]], []), [],
               ["offsets_s: {speed_kph: 1e308}"]), packing=("csv",))
# a header field beyond the csv module's limit: csv.Error
@example(case=((["time_s", "speed_kph"], [["0.0", "1.0"], ["1.0", "2.0"]], []),
               [("rename_col", 1, HUGE_FIELD)], []), packing=("csv",))
# a corrupt deflate stream: zlib.error
@example(case=((["time_s", "speed_kph"], [[_fmt(i), "1.0"] for i in range(200)], []), [], []),
         packing=("gz", 0.1))
def test_fuzzed_log_csv_loads_or_raises_log_format_error(case, packing):
    (header, rows, meta), mutations, bad_meta = case
    body = _log_csv_body(header, rows, meta, mutations, bad_meta)
    if packing[0] == "gz":
        body = gzip.compress(body, mtime=0)
        if len(packing) > 1:
            i = min(int(packing[1] * len(body)), len(body) - 2)
            body = body[:i] + bytes([body[i] ^ 0xFF, body[i + 1] ^ 0xFF]) + body[i + 2:]
    with _scratch() as folder:
        path = folder / ("fuzzed_log.csv.gz" if packing[0] == "gz" else "fuzzed_log.csv")
        path.write_bytes(body)
        _check_log_file(path)


# Parquet: columns of the generated table written with various Arrow types.
def _arrow_column(pa, cells: list[str], kind: str):
    def num(c):
        return None if c == "" else float(c)

    if kind == "float64":
        return pa.array([num(c) for c in cells], type=pa.float64())
    if kind == "float32":
        return pa.array([num(c) for c in cells], type=pa.float32())
    if kind == "nan_for_null":
        return pa.array([math.nan if c == "" else float(c) for c in cells], type=pa.float64())
    if kind == "int64":
        return pa.array([None if c == "" else int(float(c)) for c in cells], type=pa.int64())
    if kind == "uint8":
        return pa.array([None if c == "" else int(abs(float(c))) % 256 for c in cells],
                        type=pa.uint8())
    if kind == "string":
        return pa.array([None if c == "" else c for c in cells], type=pa.string())
    if kind == "dictionary":
        return pa.array([None if c == "" else c for c in cells]).dictionary_encode()
    if kind == "bool":
        return pa.array([None if c == "" else float(c) > 0 for c in cells], type=pa.bool_())
    if kind == "timestamp":
        return pa.array([None if c == "" else int(float(c)) for c in cells],
                        type=pa.timestamp("s"))
    if kind == "list":
        return pa.array([None if c == "" else [float(c)] for c in cells])
    if kind == "struct":
        return pa.array([{"v": num(c)} for c in cells])
    if kind == "decimal":
        from decimal import Decimal

        return pa.array([None if c == "" else Decimal(c).quantize(Decimal("0.001"))
                         for c in cells], type=pa.decimal128(38, 3))
    if kind == "null":
        return pa.nulls(len(cells))
    raise AssertionError(kind)


ARROW_KINDS = st.sampled_from(["float64", "float64", "float64", "float32", "nan_for_null",
                               "int64", "uint8", "string", "dictionary", "bool", "timestamp",
                               "list", "struct", "decimal", "null"])


def _parquet_mutation(n_cols: int) -> st.SearchStrategy:
    col = st.integers(0, max(n_cols - 1, 0))
    return st.one_of(
        st.tuples(st.just("kind"), col, ARROW_KINDS),
        st.tuples(st.just("drop_col"), col),
        st.tuples(st.just("rename_col"), col, st.sampled_from(
            ["x", "", "speed", "speed_kmh", "TIME_S", "soc_pct", "grade", "mode"])),
        st.tuples(st.just("dup_col"), col),
        st.tuples(st.just("nan"), col, st.integers(0, 40)),
        st.tuples(st.just("meta"), st.sampled_from([
            b"\xff\xfe", b": : {", b"[1, 2]", b"ambient_c: abc", b"offsets_s: {bogus: 1}",
            b"name: drive", b"offsets_s: {speed_kph: 1e300}"])),
        st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    )


PARQUET_CASES = log_tables().flatmap(lambda t: st.tuples(
    st.just(t), st.lists(_parquet_mutation(len(t[0])), max_size=3)))


def _parquet_body(pa, pq, header, rows, mutations, folder: Path) -> bytes:
    names = list(header)
    cells = [[r[i] for r in rows] for i in range(len(header))]
    kinds = ["string" if name == "event" else "float64" for name in names]
    meta, cut = None, None
    for m in mutations:
        op = m[0]
        if not names and op not in ("meta", "truncate"):
            continue
        if op == "kind":
            kinds[m[1] % len(names)] = m[2]
        elif op == "drop_col":
            c = m[1] % len(names)
            del names[c], cells[c], kinds[c]
        elif op == "rename_col":
            names[m[1] % len(names)] = m[2]
        elif op == "dup_col":
            c = m[1] % len(names)
            names.append(names[c])
            cells.append(cells[c])
            kinds.append(kinds[c])
        elif op == "nan" and rows:
            c = m[1] % len(names)
            cells[c] = list(cells[c])
            cells[c][m[2] % len(rows)] = "nan"
        elif op == "meta":
            meta = m[1]
        elif op == "truncate":
            cut = m[1]
    arrays = []
    for col, kind in zip(cells, kinds, strict=True):
        try:
            arrays.append(_arrow_column(pa, col, kind))
        except (ValueError, TypeError, OverflowError, ArithmeticError, pa.ArrowException):
            # this kind cannot hold these cells (text in an int column, or in a decimal
            # one: decimal.InvalidOperation is an ArithmeticError): keep text
            arrays.append(_arrow_column(pa, col, "string"))
    table = pa.Table.from_arrays(arrays, names=names) if names else pa.table({})
    if meta is not None:
        table = table.replace_schema_metadata({b"evgym": meta})
    scratch = folder / "scratch.parquet"
    pq.write_table(table, scratch)
    body = scratch.read_bytes()
    scratch.unlink()
    return body if cut is None else body[: int(cut * len(body))]


@FUZZ
@given(case=PARQUET_CASES)
@example(case=((["time_s", "speed_kph"], [["0.0", "1.0"], ["1e-300", "2.0"]], []),
               [("meta", b"offsets_s: {speed_kph: 1e300}")]))
# found by the fuzzer (2026-12-24): a list-typed column read as a 2-D array
@example(case=((["time_s", "speed_kph", "altitude_m"], [["0.0", "0.0", "0.0"],
                                                        ["0.1", "0.0", "0.0"]], []),
               [("kind", 2, "list"), ("rename_col", 2, "x")]))
# found by the fuzzer (2026-12-24): text cells in a decimal column broke the harness
@example(case=((["time_s", "speed_kph", "event"], [["0.0", "0.0", "e"], ["0.1", "0.0", "e"]],
                []), [("kind", 2, "decimal")]))
def test_fuzzed_log_parquet_loads_or_raises_log_format_error(case):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    (header, rows, _meta), mutations = case
    with _scratch() as folder:
        path = folder / "fuzzed_log.parquet"
        path.write_bytes(_parquet_body(pa, pq, header, rows, mutations, folder))
        _check_log_file(path)


# --------------------------------------------------------------------------- nesting


def _deep(depth: int) -> str:
    return "a: " + "[" * depth + "]" * depth


# PyYAML composes nested lists recursively: a document nested deeper than the recursion
# limit raised RecursionError from all three loaders. Not fuzzed above: hypothesis raises
# the recursion limit while it runs a test, and a document deep enough to reach that one
# takes seconds to parse; here a depth of the plain limit is enough (under a second).
@pytest.mark.parametrize("family", ["vehicle", "log_csv", "log_parquet"])
def test_yaml_nested_beyond_the_recursion_limit_is_a_typed_error(family):
    text = _deep(sys.getrecursionlimit())
    with _scratch() as folder:
        if family == "vehicle":
            path = folder / "deep.yaml"
            path.write_text(text, encoding="utf-8")
            with pytest.raises(ConfigError, match="nested too deeply") as exc:
                load_vehicle(path)
        elif family == "log_csv":
            path = folder / "deep.csv"
            path.write_text(f"# {text}\ntime_s,speed_kph\n0,1\n1,2\n", encoding="utf-8")
            with pytest.raises(LogFormatError, match="nested too deeply") as exc:
                load_log(path)
            assert exc.value.row == 1
        else:
            pa = pytest.importorskip("pyarrow")
            pq = pytest.importorskip("pyarrow.parquet")
            table = pa.table({"time_s": [0.0, 1.0], "speed_kph": [1.0, 2.0]})
            pq.write_table(table.replace_schema_metadata({b"evgym": text.encode()}),
                           folder / "deep.parquet")
            path = folder / "deep.parquet"
            with pytest.raises(LogFormatError, match="nested too deeply") as exc:
                load_log(path)
        assert str(path) in str(exc.value)
