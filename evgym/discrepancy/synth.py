"""Synthetic measured logs: the model with hidden effects, seen through sensors.

``synth_logs`` drives a vehicle, with some effects of the library written into
its parameters ("hidden"), over each (cycle, ambient temperature) combination,
lets its own controller decide (the Volt's rule-based supervisor, the
two-speed Bolt's best-gear rule) and samples the result as a CAN logger would
(:mod:`evgym.discrepancy.sensors`: rates, quantisation, noise, slow HVAC
updates, per-signal logging delays, a log clock that does not start at 0).

The delays are written into each log's metadata (``offsets_s``), as a logger
configuration would state them, and the loader takes them out. What was hidden
(and what was removed from the truth model) is written to ``truth.json`` beside
the logs, never into the logs, so a diagnosis cannot read it.

A folder that already holds logs or a ``truth.json`` is refused unless
``overwrite``; then only the files a previous run wrote (the logs its
``truth.json`` lists, and ``truth.json``) are deleted, and any other log there is
an error, so old logs never mix with new ones and nothing else is touched.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from evgym.config import to_mapping
from evgym.discrepancy.effects import apply_effects, get_effect, remove_effects, vehicle_kind
from evgym.discrepancy.replay import ReplayInputs, run_model
from evgym.discrepancy.sensors import DEFAULT_KINDS, DEFAULT_SENSORS, apply_overrides, measure
from evgym.errors import EvgymUserError

__all__ = ["cycle_from_spec", "parse_effect_spec", "synth_logs", "LOGGED"]

# Signals a logger records, by vehicle kind.
LOGGED = {
    "bev": ("batt_current_a", "batt_voltage_v", "soc", "hvac_w"),
    "volt": ("batt_current_a", "batt_voltage_v", "soc", "hvac_w", "fuel_rate_gps",
             "coolant_c", "catalyst_c", "eng_speed_radps", "eng_torque_nm", "mode"),
}
# ASSUMPTION: CAN logging delays up to 0.15 s (a few 50 ms message periods)
MAX_DELAY_S = 0.15


def parse_effect_spec(text: str) -> tuple[str, dict[str, float]]:
    """``NAME`` or ``NAME:param=value,param=value`` -> (name, values).

    A name without values takes the effect's typical magnitudes.
    """
    name, _, rest = text.partition(":")
    eff = get_effect(name.strip())
    values = eff.typical()
    if rest.strip():
        for item in rest.split(","):
            key, eq, val = item.partition("=")
            if not eq:
                raise EvgymUserError(f"--effect {text!r}: expected param=value, got {item!r}")
            try:
                values[key.strip()] = float(val)
            except ValueError:
                raise EvgymUserError(f"--effect {text!r}: {key.strip()} = {val!r} is not a "
                                     "number") from None
        eff.check_values(values, where=f"--effect {text!r}: ")
    return eff.name, values


def cycle_from_spec(spec: str):
    """A bundled cycle or CSV path; ``NAME[a:b]`` its part from a to b seconds (e.g.
    ``udds[0:505]``, the FTP-75 cold-start phase); ``NAME*K`` K back-to-back
    repetitions.

    Repetition makes the long logs a capacity check needs (an EPA multi-cycle
    range test repeats UDDS and HWFET the same way).
    """
    from evgym.cycles import DriveCycle, load_cycle

    name, star, times = spec.partition("*")
    name = name.strip()
    window = None
    if name.endswith("]") and "[" in name:  # NAME[a:b]: the part from a to b seconds
        name, _, rng = name[:-1].partition("[")
        a, colon, b = rng.partition(":")
        try:
            window = (float(a), float(b))
        except ValueError:
            raise EvgymUserError(f"cycle {spec!r}: expected NAME[start_s:end_s]") from None
        if not colon:
            raise EvgymUserError(f"cycle {spec!r}: expected NAME[start_s:end_s]")
    cyc = load_cycle(name)
    if window is not None:
        cyc = cyc.segment(*window)
        cyc = type(cyc)(name=f"{name}_{window[0]:g}-{window[1]:g}s", time_s=cyc.time_s,
                        speed_mps=cyc.speed_mps, grade=cyc.grade, ambient_c=cyc.ambient_c,
                        source=cyc.source)
    if not star:
        return cyc
    try:
        k = int(times)
    except ValueError:
        raise EvgymUserError(f"cycle {spec!r}: repetitions after '*' must be an integer") from None
    if k < 1:
        raise EvgymUserError(f"cycle {spec!r}: repetitions must be >= 1")
    t, v = cyc.time_s - cyc.time_s[0], cyc.speed_mps
    span = t[-1] + (t[1] - t[0])
    times_s = np.concatenate([t + i * span for i in range(k)])
    grade = None if cyc.grade is None else np.tile(cyc.grade, k)
    return DriveCycle(name=f"{cyc.name}x{k}", time_s=times_s, speed_mps=np.tile(v, k),
                      grade=grade, source=f"{cyc.source} repeated {k} times")


def _hidden_vehicle(mapping: Mapping, hidden: Mapping[str, Mapping[str, float]]):
    """The truth model: ``mapping`` with the hidden effects written in."""
    from evgym.vehicles.loader import vehicle_from_mapping

    base = vehicle_from_mapping(mapping, "<base>")
    return vehicle_from_mapping(apply_effects(mapping, base, hidden), "<hidden effects>")


def inert_effects(mapping: Mapping, hidden: Mapping[str, Mapping[str, float]],
                  removed: Sequence[str] = ()) -> dict[str, dict[str, float]]:
    """The hidden effects that hide nothing: name -> values, for each effect whose
    values (as written into the truth model) equal the nominal model's own (the
    vehicle of ``mapping`` with ``removed`` switched off), e.g. ``hvac_load`` at its
    typical magnitude on the Bolt, whose config holds those very slopes. Their logs
    are the nominal model's; to test the diagnosis on such an effect, switch it off
    in the model instead (``evgym diagnose --without NAME``)."""
    from evgym.vehicles.loader import vehicle_from_mapping

    nominal = vehicle_from_mapping(mapping, "<config>")
    if removed:
        mapping = remove_effects(mapping, nominal, removed)
        nominal = vehicle_from_mapping(mapping, "<config>")
    out = {}
    for name, values in hidden.items():
        eff = get_effect(name)
        truth = vehicle_from_mapping(apply_effects(mapping, nominal, {name: values}),
                                     "<hidden effect>")
        # the whole vehicle, not the effect's reading of it: an offset effect (an
        # extra load, a headwind) reads 0 on any vehicle
        if _same_values(to_mapping(truth), to_mapping(nominal)):
            out[eff.name] = dict(values)
    return out


def _same_values(a, b) -> bool:
    """Two :func:`~evgym.config.to_mapping` trees hold the same values (arrays
    compared element-wise, NaN equal to NaN)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_values(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same_values(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def initial_soc(vehicle) -> float:
    """BEV logs start at 90 %; Volt logs in charge sustaining, at its target."""
    if vehicle_kind(vehicle) == "volt":
        return float(vehicle.charge_sustaining.target_soc)
    return 0.9


def _log_name(cycle_name: str, ambient_c: float) -> str:
    return f"{cycle_name}_{ambient_c:+.0f}C".replace("+", "p").replace("-", "m")


def _check_request(cycles, ambients_c, seed, hidden, removed):
    """Validate a synth_logs request before anything is simulated or written.

    Returns the cycles (loaded, on a 1 s grid) and the ambient temperatures.
    """
    from evgym.discrepancy.logs import AMBIENT_RANGE_C

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise EvgymUserError(f"seed must be an integer >= 0, got {seed!r}")
    lo, hi = AMBIENT_RANGE_C
    ambients = []
    for amb in ambients_c:
        try:
            a = float(amb)
        except (TypeError, ValueError):
            raise EvgymUserError(f"ambient temperature {amb!r} is not a number") from None
        if not lo <= a <= hi:  # what the log loader accepts (NaN fails too)
            raise EvgymUserError(f"ambient temperature {a:g} degC is outside [{lo:g}, {hi:g}] "
                                 "degC, the range the log loader accepts")
        if a in ambients:
            raise EvgymUserError(f"ambient temperature {a:g} degC is given twice")
        ambients.append(a)
    if not ambients or not cycles:
        raise EvgymUserError("synth_logs needs at least one cycle and one ambient temperature")
    overlap = sorted(set(hidden) & set(removed))
    if overlap:
        raise EvgymUserError(f"effect {', '.join(overlap)} is both hidden and removed; give "
                             "each effect once")
    twice = sorted({n for n in removed if removed.count(n) > 1})
    if twice:
        raise EvgymUserError(f"effect {', '.join(twice)} is removed twice")
    loaded, names = [], {}
    for cname in cycles:
        cyc = cycle_from_spec(cname) if isinstance(cname, str) else cname
        if abs(cyc.dt_s - 1.0) > 1e-9:
            cyc = cyc.resample(1.0)
        label = cname if isinstance(cname, str) else cyc.name
        for a in ambients:
            name = _log_name(cyc.name, a)
            if name in names:
                other, b = names[name]
                if other != label:
                    why = f"cycles {other!r} and {label!r} are both named {cyc.name!r}"
                elif a == b:
                    why = f"cycle {label!r} is given twice"
                else:
                    why = (f"ambient temperatures {b:g} and {a:g} degC round to one whole "
                           "degC in the name")
                raise EvgymUserError(f"two logs would be named {name!r}: {why}")
            names[name] = (label, a)
        loaded.append(cyc)
    return loaded, ambients


def _prepare_out(out_dir: Path, overwrite: bool) -> None:
    """Refuse a folder with logs or a truth.json; with ``overwrite``, delete what an
    earlier synth_logs run wrote there (the logs its truth.json lists, and truth.json)
    and refuse if any other log is left."""
    from evgym.discrepancy.logs import _log_suffix

    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise NotADirectoryError(f"{out_dir}: not a folder")
    truth = out_dir / "truth.json"
    present = sorted(f.name for f in out_dir.iterdir() if f.is_file() and _log_suffix(f))
    if not present and not truth.exists():
        return
    if not overwrite:
        shown = ", ".join(present[:5]) + (", ..." if len(present) > 5 else "")
        what = f"{len(present)} logs ({shown})" if present else "a truth.json"
        raise EvgymUserError(f"{out_dir}: the folder already holds {what}; new logs would mix "
                             "with them (pass --overwrite to replace what an earlier synth-logs "
                             "run wrote there, or give another folder)")
    ours: list[str] = []
    if truth.exists():
        try:
            listed = json.loads(truth.read_text(encoding="utf-8"))["logs"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise EvgymUserError(f"{truth}: not a truth.json that synth-logs wrote ({exc!s}); "
                                 "nothing was deleted") from None
        if not isinstance(listed, list):
            raise EvgymUserError(f"{truth}: 'logs' must be a list of file names; nothing was "
                                 "deleted")
        for entry in listed:
            if not isinstance(entry, str) or Path(entry).name != entry \
                    or _log_suffix(Path(entry)) is None:
                raise EvgymUserError(f"{truth}: 'logs' entry {entry!r} is not a log file name "
                                     "in this folder; nothing was deleted")
            ours.append(entry)
    foreign = [n for n in present if n not in ours]
    if foreign:
        raise EvgymUserError(f"{out_dir}: holds logs that truth.json does not list, so "
                             f"synth-logs did not write them: {', '.join(foreign)}; move them or "
                             "give another folder (nothing was deleted)")
    for entry in ours:
        path = out_dir / entry
        if path.is_file():
            path.unlink()
    if truth.exists():
        truth.unlink()


def synth_logs(mapping: Mapping, *, hidden: Mapping[str, Mapping[str, float]] | None = None,
               cycles: Sequence[str] = ("udds",), ambients_c: Sequence[float] = (20.0,),
               seed: int = 0, out: str | Path | None = None, exact: bool = False,
               sensors=None, fmt: str = "csv", vehicle_name: str = "",
               removed: Sequence[str] = (), overwrite: bool = False) -> list:
    """Make one log per (cycle, ambient) pair; write them to ``out`` if given.

    mapping: the vehicle's YAML content (``read_vehicle_mapping``); hidden:
    effect name -> parameter values written into the truth model; removed:
    effects switched off in the truth model (e.g. a penalty the vehicle config
    has; recorded in truth.json with their neutral values); exact: no sensor
    noise, quantisation or delays (for tests of the pipeline); overwrite: replace
    an earlier run's files in ``out`` (module docstring). Everything is checked
    before anything is written: repeated cycles or ambient temperatures (or two
    that give one log name), ambient temperatures the loader would refuse.
    Returns the list of :class:`~evgym.discrepancy.logs.MeasuredLog` (read back
    from disk when ``out`` is given, so what is returned is what a user loads).
    """
    from evgym.discrepancy.logs import load_log, log_from_arrays, write_log
    from evgym.vehicles.loader import vehicle_from_mapping

    hidden = dict(hidden or {})
    removed = [get_effect(n).name for n in removed]
    cycles = list(cycles)
    if fmt not in ("csv", "parquet"):
        raise EvgymUserError(f"fmt must be 'csv' or 'parquet', got {fmt!r}")
    loaded, ambients = _check_request(cycles, ambients_c, seed, hidden, removed)
    inert = inert_effects(mapping, hidden, removed)
    removed_values = {}
    if removed:
        nominal = vehicle_from_mapping(mapping, "<config>")
        removed_values = {n: get_effect(n).neutral(nominal) for n in removed}
        mapping = remove_effects(mapping, nominal, removed)
    truth = _hidden_vehicle(mapping, hidden)
    kind = vehicle_kind(truth)
    logged = list(LOGGED[kind])
    if kind == "bev" and truth.n_gears > 1:
        logged.append("gear")
    rng = np.random.default_rng(seed)
    sens = dict(DEFAULT_SENSORS if sensors is None else sensors)
    out_dir = None if out is None else Path(out)
    if out_dir is not None:
        _prepare_out(out_dir, overwrite)
        out_dir.mkdir(parents=True, exist_ok=True)
    logs, index = [], []
    for cyc in loaded:
        steps = cyc.step_arrays()
        v = np.concatenate([steps["v0_mps"][:1], steps["v1_mps"]])
        for amb in ambients:
            n = len(steps["v0_mps"])
            soc0 = initial_soc(truth)
            inputs = ReplayInputs(speed_mps=v, grade=np.asarray(steps["grade"], dtype=float),
                                  ambient_c=np.full(n, amb), dt_s=1.0,
                                  initial={"soc": soc0}, name=f"{cyc.name}")
            sig, ctrl = run_model(truth, inputs, batch=1)
            step = {name: sig[name][0] for name in logged if name in sig}
            if "mode" in step:
                step["mode"] = ctrl["mode"]
            if "gear" in step:
                step["gear"] = ctrl["gear"]
            init_state = {"soc": soc0, "coolant_c": amb, "catalyst_c": amb}
            for st in ("soc", "coolant_c", "catalyst_c"):
                if st in step:
                    step[st] = np.concatenate([[init_state[st]], step[st]])
            step["speed_mps"] = v
            if kind == "volt":  # ABS wheel speed, for the speed it gives (replay.py)
                step["wheel_speed_radps"] = v / truth.drive_unit.wheel_radius_m
            if kind == "bev":  # the motor speed, for the speed it gives (replay.py)
                g_knot = np.concatenate([ctrl["gear"], ctrl["gear"][-1:]])
                ratio = np.asarray(truth.gearbox.ratios, dtype=float)[g_knot]
                step["mot_speed_radps"] = v / truth.gearbox.wheel_radius_m * ratio
            step["ambient_c"] = np.full(n, amb)
            if np.any(inputs.grade != 0.0):
                step["grade"] = inputs.grade
            delays = {} if exact else {
                s: round(float(rng.uniform(0.0, MAX_DELAY_S)), 3)
                for s in ("batt_current_a", "batt_voltage_v") if s in sens}
            use = apply_overrides(sens, **{s: {"offset_s": d} for s, d in delays.items()})
            t0 = 0.0 if exact else float(rng.integers(0, 100000)) / 10.0
            samples = measure(step, {k: DEFAULT_KINDS[k] for k in step}, t0=t0, dt_s=1.0,
                              sensors=use, rng=rng, exact=exact)
            col = use["speed_mps"].column  # a speed sensor reports a magnitude
            samples[col] = (samples[col][0], np.maximum(samples[col][1], 0.0))
            name = _log_name(cyc.name, amb)
            meta = {"name": name, "vehicle": vehicle_name or truth.name, "cycle": cyc.name,
                    "synthetic": True, "seed": int(seed),
                    "offsets_s": {use[s].column: d for s, d in delays.items()}}
            if out_dir is not None:
                path = write_log(out_dir / f"{name}.{fmt}", samples, meta)
                logs.append(load_log(path))
                index.append(path.name)
            else:
                logs.append(_in_memory(log_from_arrays, name, samples, meta))
    if out_dir is not None:
        record = {"vehicle": vehicle_name or truth.name,
                  "hidden": {n: v for n, v in hidden.items() if n not in inert},
                  "removed": removed_values, "seed": int(seed),
                  "cycles": list(cycles), "ambients_c": ambients, "logs": index}
        if inert:  # asked for, but equal to the model's own: nothing hidden
            record["not_hidden"] = inert
            record["note"] = (f"{', '.join(inert)}: the values asked for equal the vehicle "
                              "model's own, so the logs do not differ from the nominal "
                              "model there; to test the diagnosis on such an effect, "
                              "diagnose the model without it (evgym diagnose --without "
                              "NAME)")
        (out_dir / "truth.json").write_text(json.dumps(record, indent=2) + "\n")
    return logs


def _in_memory(log_from_arrays, name, samples, meta):
    """Merge per-signal samples on one time axis (NaN where not sampled)."""
    times = np.unique(np.concatenate([t for t, _ in samples.values()]))
    cols = {}
    for col, (t, vals) in samples.items():
        arr = np.full(times.shape, np.nan)
        arr[np.searchsorted(times, t)] = vals
        cols[col] = arr
    return log_from_arrays(name, cols, times, meta)
