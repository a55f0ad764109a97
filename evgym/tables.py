"""Plain-text tables for the terminal (the CLI and the evaluation harness)."""

from __future__ import annotations

from collections.abc import Sequence


def text_table(headers: Sequence[str], rows: Sequence[Sequence], *,
               left: int = 1, indent: str = "") -> str:
    """Aligned plain-text table: the first ``left`` columns left-aligned, the rest right."""
    cells = [[str(c) for c in r] for r in rows]
    widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, h in enumerate(headers)]

    def line(items):
        parts = [s.ljust(w) if i < left else s.rjust(w)
                 for i, (s, w) in enumerate(zip(items, widths, strict=True))]
        return indent + "  ".join(parts).rstrip()

    out = [line(headers), indent + "  ".join("-" * w for w in widths)]
    out += [line(r) for r in cells]
    return "\n".join(out)
