"""Tests for evgym.cycles: bundled data, CSV reader, DriveCycle operations."""

from __future__ import annotations

import copy
import csv
import dataclasses
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evgym.cycles import (
    CycleFormatError,
    DriveCycle,
    bundled_cycle_info,
    bundled_cycle_names,
    cycle_from_arrays,
    grade_from_altitude,
    load_cycle,
    read_cycle_csv,
)

# Published / README values (evgym/cycles/data/README.md).
BUNDLED = {
    # name: (duration_s, distance_km, max_speed_kph, mean_speed_kph, rows)
    "udds": (1369.0, 11.99, 91.25, 31.53, 1370),
    "hwfet": (765.0, 16.507, 96.40, 77.68, 766),
    "us06": (600.0, 12.888, 129.23, 77.33, 601),
    "wltc3b": (1800.0, 23.266, 131.30, 46.53, 1801),
}


def write(path, text: str, *, encoding: str = "utf-8", newline: str = "\n"):
    """Write ``text`` (lines joined by ``\\n``) to ``path`` with the given line ending."""
    with open(path, "w", encoding=encoding, newline="") as fh:
        fh.write(text.replace("\n", newline))
    return path


def ramp_cycle(n: int = 11, ambient: bool = False) -> DriveCycle:
    """A small cycle that accelerates and brakes, for operation tests."""
    t = np.arange(n, dtype=float)
    v = np.concatenate((np.linspace(0, 10, n // 2 + 1), np.linspace(10, 0, n - n // 2)[1:]))
    g = np.linspace(-0.02, 0.04, n)
    amb = np.linspace(-5.0, 5.0, n) if ambient else None
    return cycle_from_arrays(t, v, grade=g, ambient_c=amb, name="ramp")


# --------------------------------------------------------------------------- bundled


def test_bundled_names():
    assert bundled_cycle_names() == ["udds", "hwfet", "us06", "wltc3b"]


@pytest.mark.parametrize("name", list(BUNDLED))
def test_bundled_properties_match_published(name):
    duration, distance_km, vmax_kph, vmean_kph, rows = BUNDLED[name]
    c = load_cycle(name)
    assert c.name == name
    assert c.time_s.size == rows
    assert c.n_steps == rows - 1
    assert c.duration_s == pytest.approx(duration, rel=1e-9)
    assert c.distance_km == pytest.approx(distance_km, rel=1e-3)
    assert c.distance_m == pytest.approx(distance_km * 1000, rel=1e-3)
    assert c.max_speed_mps * 3.6 == pytest.approx(vmax_kph, rel=1e-3)
    assert c.mean_speed_mps * 3.6 == pytest.approx(vmean_kph, rel=1e-3)
    assert c.dt_s == pytest.approx(1.0)
    assert c.speed_mps[0] == 0.0 and c.speed_mps[-1] == 0.0
    assert np.all(c.grade == 0.0)
    assert c.ambient_c is None
    assert c.source.startswith("bundled:")


def test_bundled_info_matches_cycles():
    info = {row["name"]: row for row in bundled_cycle_info()}
    assert list(info) == bundled_cycle_names()
    for name, (duration, distance_km, vmax_kph, vmean_kph, _) in BUNDLED.items():
        row = info[name]
        assert set(row) == {"name", "duration_s", "distance_km", "max_speed_kph", "mean_speed_kph"}
        assert row["duration_s"] == pytest.approx(duration)
        assert row["distance_km"] == pytest.approx(distance_km, rel=1e-3)
        assert row["max_speed_kph"] == pytest.approx(vmax_kph, rel=1e-3)
        assert row["mean_speed_kph"] == pytest.approx(vmean_kph, rel=1e-3)


@pytest.mark.parametrize("alias", ["UDDS", " udds ", "Udds"])
def test_load_cycle_case_insensitive(alias):
    assert load_cycle(alias).distance_m == load_cycle("udds").distance_m


@pytest.mark.parametrize("alias", ["wltc_3b", "wltc", "WLTC3B", "WLTC_3B"])
def test_wltc_aliases(alias):
    c = load_cycle(alias)
    assert c.name == "wltc3b"
    assert c.duration_s == 1800.0


def test_bundled_file_read_directly_matches(tmp_path):
    # The bundled WLTC file has a BOM and CRLF; read a copy through the path API.
    from importlib import resources

    data = resources.files("evgym.cycles").joinpath("data", "wltc_3b.csv").read_bytes()
    assert data.startswith(b"\xef\xbb\xbf") and b"\r\n" in data
    path = tmp_path / "wltc_copy.csv"
    path.write_bytes(data)
    c = load_cycle(path)
    ref = load_cycle("wltc3b")
    assert c.name == "wltc_copy"
    np.testing.assert_array_equal(c.speed_mps, ref.speed_mps)
    np.testing.assert_array_equal(c.time_s, ref.time_s)


def test_unknown_name_hint():
    with pytest.raises(ValueError, match="did you mean 'udds'") as info:
        load_cycle("udd")
    msg = str(info.value)
    for name in bundled_cycle_names():
        assert name in msg
    assert "udd" in msg


def test_unknown_name_without_close_match():
    with pytest.raises(ValueError) as info:
        load_cycle("zzzzzz")
    assert "did you mean" not in str(info.value)
    assert "udds" in str(info.value)


def test_missing_file_is_value_error(tmp_path):
    missing = tmp_path / "nope.csv"
    with pytest.raises(ValueError, match="nope.csv"):
        load_cycle(missing)
    with pytest.raises(ValueError, match="directory"):
        load_cycle(tmp_path)


def test_load_cycle_resamples():
    c = load_cycle("us06", dt_s=0.5)
    assert c.dt_s == pytest.approx(0.5)
    assert c.time_s.size == 1201
    assert c.distance_m == pytest.approx(load_cycle("us06").distance_m, rel=1e-12)


def test_bundled_cache_is_safe():
    a = load_cycle("hwfet")
    with pytest.raises(ValueError):
        a.speed_mps[10] = 99.0
    assert load_cycle("hwfet").distance_km == pytest.approx(16.507, rel=1e-3)


# --------------------------------------------------------------------------- step arrays


@pytest.mark.parametrize("name", list(BUNDLED))
def test_step_arrays_kinetic_energy_exact(name):
    c = load_cycle(name)
    s = c.step_arrays()
    mass_kg = 1700.0
    work_j = mass_kg * s["accel_mps2"] * s["v_mean_mps"] * s["dt_s"]
    dke_j = 0.5 * mass_kg * (s["v1_mps"] ** 2 - s["v0_mps"] ** 2)
    np.testing.assert_allclose(work_j, dke_j, rtol=1e-12, atol=1e-9)
    # Starting and ending at rest, the inertial work sums to zero.
    assert work_j.sum() == pytest.approx(0.0, abs=1e-6)
    assert np.sum(s["v_mean_mps"] * s["dt_s"]) == pytest.approx(c.distance_m, rel=1e-12)


def test_step_arrays_contents():
    c = ramp_cycle()
    s = c.step_arrays()
    assert set(s) == {"dt_s", "v0_mps", "v1_mps", "v_mean_mps", "accel_mps2", "grade"}
    for arr in s.values():
        assert arr.shape == (c.n_steps,)
    np.testing.assert_array_equal(s["v0_mps"], c.speed_mps[:-1])
    np.testing.assert_array_equal(s["v1_mps"], c.speed_mps[1:])
    np.testing.assert_allclose(s["accel_mps2"], np.diff(c.speed_mps) / np.diff(c.time_s))
    np.testing.assert_allclose(s["grade"], 0.5 * (c.grade[:-1] + c.grade[1:]))
    s["v0_mps"][0] = 123.0  # fresh arrays: the cycle is not affected
    assert c.speed_mps[0] == 0.0

    ca = ramp_cycle(ambient=True)
    sa = ca.step_arrays()
    np.testing.assert_allclose(sa["ambient_c"], 0.5 * (ca.ambient_c[:-1] + ca.ambient_c[1:]))


# --------------------------------------------------------------------------- resample / segment


def test_resample_refinement_preserves_distance_and_ends():
    c = load_cycle("udds")
    r = c.resample(0.1)
    assert r.time_s[0] == c.time_s[0]
    assert r.time_s[-1] == c.time_s[-1]  # 1369 / 0.1 lands on the grid (within 1e-9)
    assert r.time_s.size == 13691
    assert r.distance_m == pytest.approx(c.distance_m, rel=1e-9)
    assert r.max_speed_mps == pytest.approx(c.max_speed_mps, rel=1e-12)
    assert r.speed_mps[0] == c.speed_mps[0] and r.speed_mps[-1] == c.speed_mps[-1]
    np.testing.assert_allclose(np.diff(r.time_s), 0.1, rtol=1e-9)


def test_resample_coarse_distance_approx_and_end_not_on_grid():
    c = load_cycle("udds")
    r = c.resample(0.7)  # 1369 / 0.7 is not an integer
    assert r.time_s[0] == 0.0
    assert r.time_s[-1] <= c.time_s[-1]
    assert c.time_s[-1] - r.time_s[-1] < 0.7
    assert r.distance_m == pytest.approx(c.distance_m, rel=1e-2)
    assert r.max_speed_mps <= c.max_speed_mps
    r2 = c.resample(2.0)
    assert r2.distance_m == pytest.approx(c.distance_m, rel=1e-2)


def test_resample_snaps_end_within_tolerance():
    c = cycle_from_arrays([0.3, 0.45, 0.6], [1.0, 2.0, 3.0])
    r = c.resample(0.1)  # 0.3 + 3 * 0.1 == 0.6000000000000001 in floating point
    assert r.time_s.size == 4
    assert r.time_s[-1] == 0.6
    assert r.speed_mps[-1] == 3.0


def test_resample_interpolates_grade_and_ambient():
    c = ramp_cycle(ambient=True)
    r = c.resample(0.5)
    np.testing.assert_allclose(r.grade, np.interp(r.time_s, c.time_s, c.grade))
    np.testing.assert_allclose(r.ambient_c, np.interp(r.time_s, c.time_s, c.ambient_c))


@pytest.mark.parametrize("dt", [0.0, -1.0, float("nan"), float("inf"), "x", 100.0])
def test_resample_bad_dt(dt):
    with pytest.raises(ValueError, match="dt_s"):
        ramp_cycle().resample(dt)


def test_segment_interpolates_ends_and_splits_distance():
    c = load_cycle("udds")
    a = c.segment(0.0, 500.5)
    b = c.segment(500.5, c.time_s[-1])
    assert a.time_s[0] == 0.0 and a.time_s[-1] == 500.5
    assert b.time_s[0] == 500.5 and b.time_s[-1] == 1369.0
    expected = np.interp(500.5, c.time_s, c.speed_mps)
    assert a.speed_mps[-1] == pytest.approx(expected)
    assert a.distance_m + b.distance_m == pytest.approx(c.distance_m, rel=1e-12)
    inner = c.segment(100.0, 200.0)
    np.testing.assert_array_equal(inner.time_s, np.arange(100.0, 201.0))
    np.testing.assert_array_equal(inner.speed_mps, c.speed_mps[100:201])


@pytest.mark.parametrize("start,end", [(5.0, 5.0), (6.0, 2.0), (-1.0, 3.0), (0.0, 11.0)])
def test_segment_bad_bounds(start, end):
    with pytest.raises(ValueError, match="segment"):
        ramp_cycle().segment(start, end)


# --------------------------------------------------------------------------- immutability


def test_arrays_read_only_and_frozen():
    c = ramp_cycle(ambient=True)
    for arr in (c.time_s, c.speed_mps, c.grade, c.ambient_c):
        assert arr.dtype == np.float64
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.name = "other"


def test_inputs_not_modified_or_aliased():
    t = np.arange(5, dtype=float)
    v = np.array([0.0, 1.0, 2.0, 1.0, 0.0])
    g = np.full(5, 0.01)
    amb = np.full(5, 20.0)
    copies = [x.copy() for x in (t, v, g, amb)]
    c = cycle_from_arrays(t, v, grade=g, ambient_c=amb)
    for original, saved in zip((t, v, g, amb), copies, strict=True):
        np.testing.assert_array_equal(original, saved)
        assert original.flags.writeable
    v[2] = 50.0  # later changes to the caller's array do not leak into the cycle
    assert c.speed_mps[2] == 2.0
    c.resample(0.5)
    c.segment(0.5, 3.5)
    c.step_arrays()
    np.testing.assert_array_equal(c.speed_mps, copies[1])


def test_pickle_and_deepcopy_stay_read_only():
    c = ramp_cycle(ambient=True)
    for clone in (pickle.loads(pickle.dumps(c)), copy.deepcopy(c)):
        np.testing.assert_array_equal(clone.speed_mps, c.speed_mps)
        np.testing.assert_array_equal(clone.ambient_c, c.ambient_c)
        assert clone.name == c.name and clone.source == c.source
        assert not clone.speed_mps.flags.writeable


def test_cycle_from_arrays_defaults_and_scalars():
    c = cycle_from_arrays([0, 1, 2], [0, 1, 0])
    np.testing.assert_array_equal(c.grade, [0.0, 0.0, 0.0])
    assert c.ambient_c is None
    assert c.name == "custom" and c.source == "<arrays>"
    c2 = cycle_from_arrays([0, 1, 2], [0, 1, 0], grade=0.02, ambient_c=-7.0)
    np.testing.assert_array_equal(c2.grade, [0.02] * 3)
    np.testing.assert_array_equal(c2.ambient_c, [-7.0] * 3)
    assert c.mean_speed_mps == pytest.approx(c.distance_m / c.duration_s)
    assert "custom" in repr(c)


@pytest.mark.parametrize(
    "kwargs,index,column,fragment",
    [
        (dict(time_s=[0, 1, 2], speed_mps=[0, 1]), None, "speed_mps", "length"),
        (dict(time_s=[0], speed_mps=[0]), None, "time_s", "at least 2"),
        (dict(time_s=[0, 1, 2], speed_mps=[0, np.nan, 0]), 1, "speed_mps", "NaN"),
        (dict(time_s=[0, 1, np.inf], speed_mps=[0, 1, 0]), 2, "time_s", "NaN or inf"),
        (dict(time_s=[0, 1, 2], speed_mps=[0, -1, 0]), 1, "speed_mps", ">= 0"),
        (dict(time_s=[0, 2, 1], speed_mps=[0, 1, 0]), 2, "time_s", "increasing"),
        (dict(time_s=[0, 1, 1], speed_mps=[0, 1, 0]), 2, "time_s", "duplicate"),
        (dict(time_s=[[0, 1], [2, 3]], speed_mps=[0, 1]), None, "time_s", "1-D"),
        (dict(time_s=[0, 1, 2], speed_mps=["a", 1, 0]), None, "speed_mps", "float"),
        (dict(time_s=[0, 1, 2], speed_mps=[0, 1, 0], grade=[0, 3.0, 0]), 1, "grade", "percent"),
        (dict(time_s=[0, 1, 2], speed_mps=[0, 1, 0], ambient_c=293.0), 0, "ambient_c", "degC"),
    ],
)
def test_cycle_from_arrays_errors(kwargs, index, column, fragment):
    with pytest.raises(CycleFormatError) as info:
        cycle_from_arrays(**kwargs)
    err = info.value
    msg = str(err)
    assert msg.startswith("<arrays>:")
    assert f"column '{column}'" in msg
    assert fragment in msg
    assert err.column == column and err.index == index and err.row is None
    if index is not None:
        assert f"index {index}" in msg


def test_cycle_format_error_is_value_error():
    assert issubclass(CycleFormatError, ValueError)


# --------------------------------------------------------------------------- CSV reading


def test_units_kph_mph_mps(tmp_path):
    kph = read_cycle_csv(write(tmp_path / "a.csv", "time_s,speed_kph\n0,0\n1,36\n2,72\n"))
    # 10 mph/s: within the acceleration bound (MAX_ABS_ACCEL_MPS2)
    mph = read_cycle_csv(write(tmp_path / "b.csv", "time_s,speed_mph\n0,0\n1,10\n2,20\n"))
    mps = read_cycle_csv(write(tmp_path / "c.csv", "time_s,speed_mps\n0,0\n1,10\n2,20\n"))
    np.testing.assert_allclose(kph.speed_mps, [0.0, 10.0, 20.0], rtol=1e-12)
    np.testing.assert_allclose(mph.speed_mps, [0.0, 4.4704, 8.9408], rtol=1e-12)
    np.testing.assert_allclose(mps.speed_mps, kph.speed_mps, rtol=1e-12)
    assert kph.name == "a" and kph.source == str(tmp_path / "a.csv")
    assert read_cycle_csv(tmp_path / "a.csv", name="mine").name == "mine"


def test_grade_pct_ambient_and_ignored_columns(tmp_path):
    text = (
        " Time_S , speed_kph ,grade_pct,ambient_c,note,soc\n"
        "0,0,3,-10.5,start,0.9\n"
        "\n"
        "1,18,-2.5,-10,,0.89\n"
        "2,0,0,-9,end,x\n"
    )
    c = read_cycle_csv(write(tmp_path / "g.csv", text))
    np.testing.assert_allclose(c.grade, [0.03, -0.025, 0.0])
    np.testing.assert_allclose(c.ambient_c, [-10.5, -10.0, -9.0])
    np.testing.assert_allclose(c.speed_mps, [0.0, 5.0, 0.0])


def test_bom_and_crlf_user_file(tmp_path):
    path = write(
        tmp_path / "bom.csv",
        "time_s,speed_mps\n0,0\n1,2.5\n2,0\n",
        encoding="utf-8-sig",
        newline="\r\n",
    )
    assert path.read_bytes().startswith(b"\xef\xbb\xbf")
    c = read_cycle_csv(path)
    np.testing.assert_array_equal(c.speed_mps, [0.0, 2.5, 0.0])


def test_fastsim_round_trip(tmp_path):
    ref = load_cycle("us06")
    grade = np.linspace(-0.05, 0.05, ref.time_s.size)
    src = cycle_from_arrays(ref.time_s, ref.speed_mps, grade=grade, name="us06g")
    path = tmp_path / "fastsim.csv"
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["cycSecs", "cycMps", "cycGrade", "cycRoadType"])
        for row in zip(src.time_s, src.speed_mps, src.grade, strict=True):
            writer.writerow([repr(float(x)) for x in row] + ["0"])
    back = read_cycle_csv(path)
    np.testing.assert_array_equal(back.time_s, src.time_s)
    np.testing.assert_array_equal(back.speed_mps, src.speed_mps)
    np.testing.assert_array_equal(back.grade, src.grade)  # rise/run, not percent
    assert back.distance_m == pytest.approx(ref.distance_m, rel=1e-12)


def test_to_csv_round_trip(tmp_path):
    src = ramp_cycle(ambient=True)
    path = src.to_csv(tmp_path / "out.csv")
    header = path.read_text().splitlines()[0]
    assert header == "time_s,speed_mps,grade_pct,ambient_c"
    back = read_cycle_csv(path, name="ramp")
    np.testing.assert_array_equal(back.time_s, src.time_s)
    np.testing.assert_array_equal(back.speed_mps, src.speed_mps)
    np.testing.assert_allclose(back.grade, src.grade, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(back.ambient_c, src.ambient_c)
    no_amb = ramp_cycle().to_csv(tmp_path / "noamb.csv")
    assert no_amb.read_text().splitlines()[0] == "time_s,speed_mps,grade_pct"


BAD_CSVS = [
    # (content, row, column or None, message fragment)
    ("time_s,grade_pct\n0,0\n1,0\n", 1, None, "found columns: 'time_s', 'grade_pct'"),
    ("t,v\n0,0\n1,1\n", 1, None, "missing required column 'time_s'"),
    ("cycSecs,cycGrade\n0,0\n1,0\n", 1, None, "missing required column 'cycMps'"),
    ("", 1, None, "empty file"),
    ("\n\n", 1, None, "empty file"),
    ("time_s,speed_mps\n", 2, None, "no data rows"),
    ("time_s,speed_mps\n0,0\n", 2, None, "at least 2"),
    ("time_s,speed_kph\n0,0\n1,abc\n2,0\n", 3, "speed_kph", "not a number: 'abc'"),
    ("time_s,speed_kph\n0,0\n1,nan\n2,0\n", 3, "speed_kph", "NaN or inf"),
    ("time_s,speed_kph\n0,0\n1,0\n2,-inf\n", 4, "speed_kph", "NaN or inf"),
    ("time_s,speed_kph\n0,0\n1,\n2,0\n", 3, "speed_kph", "empty cell"),
    ("time_s,speed_kph\n0,0\n1\n2,0\n", 3, "speed_kph", "missing cell"),
    ("time_s,speed_kph\n0,0\n1,5,7\n2,0\n", 3, None, "3 cells"),
    ("time_s,speed_kph\n0,0\n1,-3.6\n2,0\n", 3, "speed_kph", "speed must be >= 0, got -3.6"),
    ("time_s,speed_kph\n0,0\n2,1\n1,0\n", 4, "time_s", "strictly increasing"),
    ("time_s,speed_kph\n0,0\n1,1\n1,0\n", 4, "time_s", "duplicate time"),
    ("time_s,speed_kph\n0,0\n\n1,1\n1,0\n", 5, "time_s", "duplicate time"),  # blank line counted
    ("time_s,speed_kph,speed_mps\n0,0,0\n1,1,1\n", 1, "speed_mps", "both speed_kph and speed_mps"),
    ("time_s,speed_mps,grade_pct,altitude_m\n0,0,0,0\n1,1,0,0\n", 1, "altitude_m", "both"),
    (
        "time_s,speed_kmh\n0,0\n1,1\n",
        1,
        "speed_kmh",
        "unknown speed unit in column 'speed_kmh'; expected one of speed_kph, speed_mph, speed_mps",
    ),
    ("time_s,speed_ms\n0,0\n1,1\n", 1, "speed_ms", "unknown speed unit"),
    ("time_s,speed_mps,grade\n0,0,0\n1,1,0\n", 1, "grade", "unknown grade unit"),
    ("time_s,speed_mps,altitude_ft\n0,0,0\n1,1,0\n", 1, "altitude_ft", "unknown altitude unit"),
    ("time_s,speed_mps,time_s\n0,0,0\n1,1,1\n", 1, "time_s", "duplicate column"),
    ("time_s,cycSecs,cycMps\n0,0,0\n1,1,1\n", 1, None, "both 'time_s'"),
    ("cycSecs,cycMps,cycGrade\n0,0,0\n1,1,3\n", 3, "cycGrade", "rise/run"),
    ("time_s,speed_mps,ambient_c\n0,0,20\n1,1,293.15\n", 3, "ambient_c", "degC"),
    # beyond the models' ambient range (-40..55 degC), not only beyond plausibility
    ("time_s,speed_mps,ambient_c\n0,0,20\n1,1,60\n", 3, "ambient_c", "outside [-40, 55]"),
    # a percent column is reported in percent
    ("time_s,speed_mps,grade_pct\n0,0,0\n1,1,150\n", 3, "grade_pct",
     "value 150 % is outside +/-100 %"),
    # other names of grade / altitude, FASTSim's grade beside time_s: not dropped
    ("time_s,speed_mps,elevation_m\n0,0,0\n1,1,1\n", 1, "elevation_m", "looks like altitude"),
    ("time_s,speed_mps,cycGrade\n0,0,0\n1,1,0\n", 1, "cycGrade", "FASTSim column"),
]


@pytest.mark.parametrize("content,row,column,fragment", BAD_CSVS)
def test_bad_csv_errors_name_file_row_column(tmp_path, content, row, column, fragment):
    path = write(tmp_path / "bad_cycle.csv", content)
    with pytest.raises(CycleFormatError) as info:
        read_cycle_csv(path)
    err = info.value
    msg = str(err)
    assert msg.startswith(f"{path}: ")
    assert f"row {row}" in msg
    assert err.file == str(path) and err.row == row
    if column is not None:
        assert f"column '{column}'" in msg
        assert err.column == column
    assert fragment in msg


def test_bad_csv_via_load_cycle_names_file(tmp_path):
    path = write(tmp_path / "log.csv", "time_s,speed_mps\n0,0\n1,x\n")
    with pytest.raises(CycleFormatError, match=r"log\.csv: row 3, column 'speed_mps'"):
        load_cycle(path)


def test_non_utf8_file(tmp_path):
    path = tmp_path / "latin.csv"
    path.write_bytes(b"time_s,speed_mps\n0,0\n1,\xe9\n")
    with pytest.raises(CycleFormatError, match="UTF-8"):
        read_cycle_csv(path)


# --------------------------------------------------------------------------- altitude -> grade


def constant_speed_hill(slope: float, n: int = 601, speed_mps: float = 10.0):
    """Time, speed and altitude of a drive at constant speed up a constant slope."""
    t = np.arange(n, dtype=float)
    v = np.full(n, speed_mps)
    altitude = 150.0 + slope * speed_mps * t
    return t, v, altitude


def test_altitude_constant_slope_gives_grade(tmp_path):
    t, v, h = constant_speed_hill(0.03)
    lines = ["time_s,speed_mps,altitude_m"] + [
        ",".join(repr(float(x)) for x in row) for row in zip(t, v, h, strict=True)
    ]
    c = read_cycle_csv(write(tmp_path / "hill.csv", "\n".join(lines) + "\n"))
    assert c.grade[30:-30] == pytest.approx(np.full(c.grade.size - 60, 0.03), abs=1e-4)
    assert c.grade == pytest.approx(np.full(c.grade.size, 0.03), abs=1e-3)


def test_altitude_filter_smooths_quantized_altitude():
    t, v, h = constant_speed_hill(0.03)
    coarse = np.round(h)  # 1 m resolution, as from a map lookup
    raw = np.gradient(coarse) / np.gradient(v * t)
    filtered = grade_from_altitude(t, v, coarse)
    assert np.max(np.abs(raw[30:-30] - 0.03)) > 0.02  # unfiltered: spiky
    assert np.max(np.abs(filtered[30:-30] - 0.03)) < 0.005
    np.testing.assert_array_equal(coarse, np.round(h))  # input untouched


def test_altitude_grade_clipped_zero_when_stopped_and_short_trace():
    t, v, h = constant_speed_hill(0.5)
    assert np.allclose(grade_from_altitude(t, v, h), 0.3)
    stopped = grade_from_altitude(t, np.zeros_like(v), h)
    np.testing.assert_array_equal(stopped, 0.0)
    ts, vs, hs = constant_speed_hill(-0.04, n=6)  # too short for filtfilt: unfiltered
    np.testing.assert_allclose(grade_from_altitude(ts, vs, hs), -0.04, rtol=1e-12)


def test_altitude_non_unit_time_step():
    t = np.arange(0.0, 60.0, 0.5)
    v = np.full(t.size, 8.0)
    h = 10.0 - 0.02 * v * t
    g = grade_from_altitude(t, v, h)
    assert g == pytest.approx(np.full(t.size, -0.02), abs=1e-3)


# --------------------------------------------------------------------------- properties


@settings(max_examples=60, deadline=None)
@given(
    speeds=st.lists(st.floats(0.0, 60.0, allow_nan=False), min_size=2, max_size=80),
    step=st.floats(0.05, 5.0),
    dt=st.floats(0.1, 3.0),
)
def test_property_distance_and_resample_max(speeds, step, dt):
    t = np.arange(len(speeds)) * step
    c = cycle_from_arrays(t, speeds)
    assert c.distance_m >= 0.0
    assert c.distance_m <= c.max_speed_mps * c.duration_s * (1 + 1e-12)
    if dt < c.duration_s:
        r = c.resample(dt)
        assert r.max_speed_mps <= c.max_speed_mps
        assert np.all(r.speed_mps >= 0.0)
        assert r.time_s[0] == c.time_s[0] and r.time_s[-1] <= c.time_s[-1]
        assert r.distance_m >= 0.0
