"""The docs cannot go stale: generated pages, the site build, the README's and the
tutorials' code blocks.

- The env, CLI and vehicle reference pages under docs/ must be what
  ``python -m evgym.docgen`` writes from the code today.
- ``mkdocs build --strict`` must pass (skipped, saying why, where mkdocs, its
  Material theme or mkdocstrings is not installed; the ``test`` extra installs them).
- Every ``python`` and ``bash`` code block of README.md and of the tutorials runs as
  written, in a fresh folder. A block is skipped only where the line just before its
  opening fence is the marker ``<!-- docs-test: skip REASON -->`` (for installs, the
  full test suite, runs of minutes); the reason is printed with the skip.
- A tutorial block followed by a ``text`` block marked ``<!-- docs-test: output -->``
  (the line just before its fence) must print exactly that text. Where a line varies
  from run to run (a wall time), the marker ``<!-- docs-test: output ... -->`` lets
  ``...`` in a line of the text stand for any characters within that line; every
  other character, and the number of lines, must still match.
- Every page under docs/tutorials/ is such a tutorial: its blocks run top to bottom in
  one fresh folder (a block sees the files the blocks above it wrote).
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evgym import docgen

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))
SKIP = re.compile(r"<!--\s*docs-test:\s*skip\s*(.*?)\s*-->")
OUTPUT = re.compile(r"<!--\s*docs-test:\s*output\s*(\.\.\.)?\s*-->")
FENCE = re.compile(r"^```(\w*)\s*$")


def code_blocks(path: Path) -> list[dict]:
    """Fenced blocks of a Markdown file: language, code, line, skip reason, and
    whether the block is marked as the expected output of the block before it."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != "```":
            j += 1
        before = lines[i - 1] if i > 0 else ""
        skip = SKIP.search(before)
        output = OUTPUT.search(before)
        blocks.append({"lang": m.group(1), "code": "\n".join(lines[i + 1:j]) + "\n",
                       "line": i + 1, "skip": skip.group(1) if skip else None,
                       "output": bool(output),
                       "ellipsis": bool(output and output.group(1))})
        i = j + 1
    return blocks


def output_matches(expected: str, out: str, ellipsis: bool) -> bool:
    """Whether ``out`` is ``expected``: exactly, or with ``ellipsis`` line by line where
    ``...`` in an expected line stands for any characters within that line."""
    if not ellipsis:
        return out == expected
    want, got = expected.split("\n"), out.split("\n")
    if len(want) != len(got):
        return False
    for w, g in zip(want, got, strict=True):
        pattern = ".*".join(re.escape(part) for part in w.split("..."))
        if re.fullmatch(pattern, g) is None:
            return False
    return True


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["MPLBACKEND"] = "Agg"
    env["OMP_NUM_THREADS"] = "1"  # torch: one thread, as fast on a small MLP, no contention
    env.setdefault("NO_MKDOCS_2_WARNING", "1")
    return env


def run_block(block: dict, cwd: Path, timeout: float = 600.0) -> str:
    if block["lang"] == "python":
        cmd = [sys.executable, "-c", block["code"]]
    else:
        cmd = ["bash", "-euo", "pipefail", "-c", block["code"]]
    p = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True,
                       timeout=timeout)
    assert p.returncode == 0, (f"block at line {block['line']} failed (rc {p.returncode}):\n"
                               f"{block['code']}\n--- stdout\n{p.stdout[-3000:]}\n"
                               f"--- stderr\n{p.stderr[-3000:]}")
    return p.stdout


# --------------------------------------------------------------------------- generated pages


def test_generated_reference_pages_match_the_code():
    stale = docgen.stale_pages(DOCS)
    assert not stale, (f"generated docs pages differ from the code: {stale}; run "
                       "`python -m evgym.docgen` and commit the pages")


def test_a_reward_term_change_makes_the_env_page_stale(monkeypatch):
    from evgym.envs import bev_env

    (doc,) = [d for d in docgen.single_env_docs() if d.page == "BoltBEV-v0"]
    committed = (DOCS / "envs" / "BoltBEV-v0.md").read_text(encoding="utf-8")
    assert docgen.env_page(doc).rstrip("\n") + "\n" == committed
    original = bev_env.BEVCore.reward_terms

    def with_comfort(self, result, demand, controls):
        terms = original(self, result, demand, controls)
        terms["comfort"] = 0.0 * terms["energy"]
        return terms

    monkeypatch.setattr(bev_env.BEVCore, "reward_terms", with_comfort)
    page = docgen.env_page(doc)
    assert page != committed
    assert "| `comfort` |" in page


def test_real_trip_page_lists_every_bev_and_format_and_drives_the_example():
    from evgym.discrepancy.log_formats import bundled_log_formats
    from evgym.vehicles.kind import vehicle_kind
    from evgym.vehicles.loader import bundled_vehicle_names, load_vehicle

    page = docgen.real_trips_page()
    for name in bundled_vehicle_names():
        listed = f"| `{name}` |" in page
        assert listed == (vehicle_kind(load_vehicle(name)) == "bev"), name
    for name in bundled_log_formats():
        assert f"| `{name}` |" in page
    log, cycle = docgen._example_trip()
    # the cycle keeps the made-up log's route: its 12 m hill and its -2 degC
    dist = np.sum(0.5 * (cycle.speed_mps[1:] + cycle.speed_mps[:-1]) * np.diff(cycle.time_s))
    rise = np.cumsum(cycle.grade[:-1] * 0.5 * (cycle.speed_mps[1:] + cycle.speed_mps[:-1])
                     * np.diff(cycle.time_s))
    assert abs(rise.max() - 12.0) < 0.5 and abs(rise[-1]) < 0.5
    assert f"{dist / 1000:.3f} km" in page and np.all(cycle.ambient_c == -2.0)
    assert "180 steps" in page


def test_observation_meanings_come_from_the_docstrings():
    # every feature of every single-agent env has a meaning from its docstring table
    for d in docgen.single_env_docs():
        text = (DOCS / "envs" / f"{d.page}.md").read_text(encoding="utf-8")
        rows = [r for r in text.splitlines() if re.match(r"\| \d+ \| `", r)]
        assert rows, d.page
        empty = [r for r in rows if r.endswith("| - |")]
        assert not empty, f"{d.page}: features without a meaning: {empty}"


# --------------------------------------------------------------------------- site build


def test_mkdocs_build_strict(tmp_path):
    missing = [m for m in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python")
               if importlib.util.find_spec(m.split(".")[0]) is None
               or (m.count(".") and importlib.util.find_spec(m) is None)]
    if missing:
        pytest.skip(f"mkdocs build not checked: {', '.join(missing)} not installed "
                    "(pip install -e '.[test]' installs them)")
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f",
                        str(ROOT / "mkdocs.yml"), "-d", str(tmp_path / "site")],
                       cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-4000:]
    assert (tmp_path / "site" / "envs" / "VoltPHEV-v0" / "index.html").is_file()


# --------------------------------------------------------------------------- code blocks


def _runnable(path: Path):
    return [pytest.param(b, id=f"{path.name}:{b['line']}")
            for b in code_blocks(path) if b["lang"] in ("python", "bash")]


def test_readme_has_code_blocks_and_keeps_the_ci_test_command():
    blocks = code_blocks(ROOT / "README.md")
    assert [b for b in blocks if b["lang"] == "python" and not b["skip"]]
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    command = 'pip install -e ".[test]" && python -m pytest -q -n auto'
    assert command in ci
    assert any(command in b["code"] for b in blocks if b["lang"] == "bash")


# the pages whose blocks run one by one (each in a fresh folder)
EXAMPLE_PAGES = (ROOT / "README.md", DOCS / "what-is-there.md")


@pytest.mark.parametrize("block", [b for p in EXAMPLE_PAGES for b in _runnable(p)])
def test_example_code_block_runs(block, tmp_path):
    if block["skip"]:
        pytest.skip(f"line {block['line']}: {block['skip']}")
    run_block(block, tmp_path)


def test_an_ellipsis_stands_for_text_within_one_line_only():
    shown = "train: 2048 steps in ... s\nus06: 590.4 g\n"
    assert output_matches(shown, "train: 2048 steps in 25 s\nus06: 590.4 g\n", True)
    assert not output_matches(shown, "train: 2048 steps in 25 s\nus06: 590.5 g\n", True)
    assert not output_matches(shown, "train: 2048 steps in 25 s\n", True)
    assert not output_matches(shown, "train: 2048 steps in 25 s\nextra\nus06: 590.4 g\n",
                              True)
    assert not output_matches(shown, "train: 2048 steps in 25 s\nus06: 590.4 g\n", False)
    # without the marker's ellipsis, "..." is literal text
    assert output_matches("a ... b\n", "a ... b\n", False)
    blocks = code_blocks(DOCS / "tutorials" / "train-ppo-volt.md")
    assert any(b["ellipsis"] for b in blocks) and all(b["output"] for b in blocks
                                                       if b["ellipsis"])


def test_code_fences_are_balanced():
    for path in [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]:
        fences = [k + 1 for k, line in enumerate(path.read_text(encoding="utf-8").splitlines())
                  if line.startswith("```")]
        assert len(fences) % 2 == 0, f"{path}: an unclosed code fence (fence lines {fences})"


@pytest.mark.parametrize("path", TUTORIALS, ids=[p.name for p in TUTORIALS])
def test_tutorial_runs_and_prints_what_the_page_shows(path, tmp_path):
    blocks = code_blocks(path)
    ran = 0
    for k, block in enumerate(blocks):
        if block["lang"] not in ("python", "bash") or block["skip"]:
            continue
        out = run_block(block, tmp_path)
        ran += 1
        nxt = blocks[k + 1] if k + 1 < len(blocks) else None
        if nxt is not None and nxt["output"]:
            assert output_matches(nxt["code"], out, nxt["ellipsis"]), (
                f"{path.name} line {block['line']}: the page shows\n{nxt['code']}\n"
                f"the code prints\n{out}")
    assert ran, f"{path.name} has no runnable block"
