"""The keyword arguments of the envs as one validated options object per env family.

An env family (the Bolt envs, the Volt env) declares its arguments once, as the
fields of a frozen dataclass derived from :class:`EnvOptions`: name, default, a
one-line meaning and the check of the value. The single env, its vector env and
``gymnasium.make(id, **kwargs)`` all build the options from the keywords they are
given (:meth:`EnvOptions.from_kwargs`), and the core is built from the options, so
a new argument is one new field. The envs' ``__init__`` signatures are generated
from the fields (:func:`options_signature`), so ``help()``, ``inspect.signature``
and the generated env pages (``python -m evgym.docgen``) list the same arguments.

Checks that need only the value (types, ranges, choices, one option against
another) run when the options are built, each raising :class:`ValueError` (an
unknown keyword: :class:`EnvOptionsError`, with the closest known name) that
names the option. Checks that need the vehicle or the loaded cycles (an initial
SOC above the vehicle's ``soc_min``, a preview of at least one step) run in the
core. The options keep the values as given; they never modify them.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Mapping
from typing import Any

from evgym.config import close_match
from evgym.cycles.cycle import AMBIENT_RANGE_C
from evgym.envs.core import (
    BATT_TEMP_RANGE_C,
    DEFAULT_MIN_SEGMENT_S,
    _flag,
    _horizon_list,
    _positive,
    as_range,
)
from evgym.errors import EvgymUserError

RENDER_MODES = (None, "rgb_array")
# Assumption (ours): unmet demand weighs 10x battery energy, as the built-in
# best_gear rule (evgym.controllers.bev) counts it.
DEFAULT_UNMET_PENALTY = 10.0


class EnvOptionsError(EvgymUserError):
    """An env keyword argument that no option of the env family has."""


def check_choice(value, name: str, choices) -> None:
    """``value`` must be one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")


def option(default, doc: str, check: Callable[[Any, str], Any] | None = None):
    """A field of an options dataclass: its default, its meaning (one line, for the
    docs) and ``check(value, name)``, which raises ValueError for a bad value (its
    return value is ignored: the options keep the value as given)."""
    return dataclasses.field(default=default, metadata={"doc": doc, "check": check})


# --------------------------------------------------------------------------- checks


def _number_or_range(lo: float, hi: float, *, none_ok: bool):
    def check(value, name):
        if value is None and none_ok:
            return
        as_range(value, name, lo, hi)
    return check


def _non_negative(value, name):
    _positive(value, name, allow_zero=True)


def _positive_or_none(value, name):
    _positive(value, name, allow_none=True)


def _render_mode(value, name):
    check_choice(value, name, RENDER_MODES)


AMBIENT_CHECK = _number_or_range(*AMBIENT_RANGE_C, none_ok=True)


# --------------------------------------------------------------------------- base


@dataclasses.dataclass(frozen=True)
class EnvOptions:
    """The arguments every env family shares: the episodes (cycles, initial SOC,
    ambient, segments, time step), the observation's previews, the unmet-demand
    penalty and the render mode. A family adds its own fields and may change a
    default (a redefined field keeps its place)."""

    vehicle: Any = option(None, "bundled vehicle name, YAML path or parameters object")
    # the choice of action mode is checked by the core, against the env's own list
    action_mode: str | None = option(None, "what an action sets (see Action)")
    cycles: Any = option(None, "cycle set: bundled names, CSV paths or DriveCycles; each "
                               "episode draws one (None: [\"wltc3b\"])")
    init_soc: Any = option(0.9, "initial SOC, a number or a (low, high) range drawn per "
                                "episode", _number_or_range(0.0, 1.0, none_ok=False))
    ambient_c: Any = option(None, "ambient temperature in degC, a number or a range; None: "
                                  "the cycle's ambient column, else 20",
                            AMBIENT_CHECK)
    batt_temp_c: Any = option(None, "initial battery temperature in degC, a number or a "
                                    "range; None: the ambient",
                              _number_or_range(*BATT_TEMP_RANGE_C, none_ok=True))
    random_segment: bool = option(False, "drive a random sub-segment of the cycle", _flag)
    min_segment_s: float = option(DEFAULT_MIN_SEGMENT_S, "shortest random segment in s",
                                  _positive)
    max_segment_s: float | None = option(None, "longest random segment in s (None: the whole "
                                               "cycle)", _positive_or_none)
    dt_s: float | None = option(None, "resample every cycle onto this step in s (None: the "
                                      "cycles' own common step)", _positive_or_none)
    preview_s: float = option(5.0, "speed preview of the observation in s (0: none)",
                              _non_negative)
    route_preview_s: Any = option((), "horizons in s of a navigation-style route preview "
                                      "(mean speed ahead, time to go)", _horizon_list)
    unmet_penalty: float = option(DEFAULT_UNMET_PENALTY, "reward units per unit of unmet "
                                                         "demand energy (assumption)",
                                  _non_negative)
    render_mode: str | None = option(None, "None or \"rgb_array\" (a 480x640x3 uint8 "
                                           "dashboard)", _render_mode)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            check = f.metadata.get("check")
            if check is not None:
                check(getattr(self, f.name), f.name)
        self.check_together()

    def check_together(self) -> None:
        """Checks of one option against another (subclasses extend it)."""
        lo, hi = self.min_segment_s, self.max_segment_s
        if hi is not None and float(hi) < float(lo):
            raise ValueError(f"max_segment_s must be >= min_segment_s ({float(lo):g}),"
                             f" got {hi!r}")

    # ---- building

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_kwargs(cls, kwargs: Mapping[str, Any]):
        """The options from an env's keyword arguments; an unknown keyword is an
        :class:`EnvOptionsError` naming it and the closest known option."""
        names = cls.names()
        for key in kwargs:
            if key not in names:
                raise EnvOptionsError(f"unknown env option {key!r}{close_match(key, names)} "
                                      f"(options: {', '.join(names)})")
        return cls(**kwargs)

    def core_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the family's core (everything but ``render_mode``,
        which becomes ``record_history``)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["record_history"] = out.pop("render_mode") is not None
        return out

    @classmethod
    def docs(cls) -> list[tuple[str, Any, str]]:
        """(name, default, meaning) of every option, in order."""
        return [(f.name, f.default, f.metadata.get("doc", "")) for f in dataclasses.fields(cls)]


def options_signature(options_cls: type[EnvOptions], *, leading=()) -> inspect.Signature:
    """The signature of an env ``__init__`` that takes ``options_cls``'s fields as
    keyword-only arguments, after ``self`` and the ``leading`` parameters."""
    params = [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD), *leading]
    params += [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default)
               for name, default, _ in options_cls.docs()]
    return inspect.Signature(params)
