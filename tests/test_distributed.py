"""Ray batch work: evgym.distributed.ray_map and ``evaluate --workers``."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from evgym.cli import main
from evgym.distributed import RayNotInstalled, ray_map


def _slow_square(x, delay):
    import time

    time.sleep(delay)
    return x * x


def _fails(x):
    if x == 2:
        raise KeyError(f"cell {x}")
    return x


def _cycle(folder, name, seconds, top_kph):
    """Accelerate for a fifth of the cycle, cruise, brake to a stop in the last third."""
    t = np.arange(seconds + 1)
    v = np.interp(t, [0, seconds // 5, 2 * seconds // 3, seconds], [0.0, top_kph, top_kph, 0.0])
    path = folder / f"{name}.csv"
    path.write_text("time_s,speed_kph\n" + "".join(f"{ti},{vi:.3f}\n"
                                                    for ti, vi in zip(t, v, strict=True)))
    return str(path)


@pytest.fixture(scope="module")
def short_cycle(tmp_path_factory):
    return _cycle(tmp_path_factory.mktemp("cycles"), "short90", 90, 60.0)


@pytest.fixture(scope="module")
def fast_cycle(tmp_path_factory):
    return _cycle(tmp_path_factory.mktemp("cycles"), "fast120", 120, 110.0)


@pytest.fixture(scope="module")
def by_value(ray_local):
    """The helpers above travel to the workers by value (the workers cannot import
    this test module by name)."""
    ray_local.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray_local.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def test_ray_map_keeps_the_order_of_the_items(by_value):
    # the first items sleep longest, so they finish last: the order is restored
    items = [(i, 0.3 if i < 2 else 0.0) for i in range(6)]
    seen = []
    out = ray_map(_slow_square, items, workers=2, progress=lambda d, n: seen.append((d, n)))
    assert out == [i * i for i in range(6)]
    assert seen[-1] == (6, 6) and len(seen) == 6


def test_a_failing_cell_raises_its_own_exception(by_value):
    with pytest.raises(KeyError, match="cell 2"):
        ray_map(_fails, [(i,) for i in range(4)], workers=2)


def test_without_ray_the_error_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(RayNotInstalled, match=r"pip install 'evgym\[ray\]'"):
        ray_map(_fails, [(1,)], workers=2, what="evaluate --workers")


def test_cli_without_ray_is_a_user_error(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    rc = main(["evaluate", "--vehicle", "bolt", "--agents", "max-regen", "--cycles", "udds",
               "--workers", "2"])
    err = capsys.readouterr().err
    assert rc == 2 and "evgym: error: evaluate --workers" in err and "evgym[ray]" in err


def _strip_wall(x):
    """Without ``wall_s`` (an episode's run time, and its spread in ``std``)."""
    if isinstance(x, dict):
        return {k: _strip_wall(v) for k, v in x.items() if k != "wall_s"}
    if isinstance(x, list):
        return [_strip_wall(v) for v in x]
    return x


def test_evaluate_on_ray_equals_the_serial_run_bitwise(ray_local, short_cycle, fast_cycle):
    from evgym.agents.harness import evaluate, json_rows

    kw = dict(vehicle="bolt2", agents=["best-gear", "max-regen", "dp"],
              cycles=[short_cycle, fast_cycle], seeds=2)
    serial = evaluate(**kw)
    on_ray = evaluate(**kw, workers=2)
    assert [(r["agent"], r["cycle"]) for r in on_ray] == [(r["agent"], r["cycle"])
                                                          for r in serial]
    # every field, as JSON text (floats printed with all their digits: bit for bit)
    # and the traces byte for byte; only each episode's own run time differs
    assert (json.dumps(_strip_wall(json_rows(on_ray)), sort_keys=True)
            == json.dumps(_strip_wall(json_rows(serial)), sort_keys=True))
    for a, b in zip(serial, on_ray, strict=True):
        assert a["trace"].keys() == b["trace"].keys()
        for key in a["trace"]:
            x, y = np.asarray(a["trace"][key]), np.asarray(b["trace"][key])
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), key
    assert all(r["gap_to_dp"] is not None for r in serial)


def test_cli_workers_prints_the_serial_table(ray_local, short_cycle, capsys):
    args = ["evaluate", "--vehicle", "bolt", "--agents", "max-regen", "--cycles",
            short_cycle, "--seeds", "2", "--json"]
    assert main(args) == 0
    serial = json.loads(capsys.readouterr().out)["results"]
    assert main(args + ["--workers", "2"]) == 0
    on_ray = json.loads(capsys.readouterr().out)["results"]
    assert _strip_wall(on_ray) == _strip_wall(serial)


def test_ray_is_imported_only_for_workers(short_cycle):
    # the CLI's parser and a serial evaluate never import Ray
    import subprocess

    code = ("import sys\nfrom evgym.cli import build_parser\nbuild_parser()\n"
            "from evgym.agents.harness import evaluate\n"
            f"evaluate('bolt', ['max-regen'], [{short_cycle!r}])\n"
            "print('ray' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"
