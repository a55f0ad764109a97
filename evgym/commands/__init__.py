"""CLI subcommands that live in their own modules: add_parser(subparsers), run(args)."""

import math


def json_safe(x):
    """JSON-safe copy: non-finite floats become None (JSON has no NaN or inf)."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
