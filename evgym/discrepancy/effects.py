"""The effect library: named physical terms the model may be missing.

Each effect is a small class with a stable ``name``, a tuple of parameters
(unit, bounds, typical magnitude, the value that means "absent") and two
methods: :meth:`Effect.current` reads the effect's parameter values from a
built vehicle, :meth:`Effect.write` writes values into a vehicle *mapping* (the
YAML content). The physics itself lives in :mod:`evgym.physics`; an effect only
says which configuration keys carry it, so a fitted effect is just a new
vehicle config (``evgym simulate --config NEW.yaml`` runs it).

Two kinds of parameter:

- ``absolute``: the value is a configuration value (e.g. the head wind in m/s);
  ``neutral`` is the value at which the effect is absent (0 m/s), or ``None``
  when the model always has some value (the regen cut-off speed).
- ``offset``: the value is added to what the vehicle already has (e.g. extra
  accessory watts); its current value is 0 by definition.

Add your own effect by subclassing :class:`Effect` and decorating it with
:func:`register_effect`::

    @register_effect
    class TyreWear(Effect):
        name = "tyre_wear"
        summary = "worn tyres roll with less resistance"
        params = (EffectParam("a_change_n", "N", -30.0, 30.0, typical=-10.0, kind="offset"),)

        def write(self, mapping, vehicle, values):
            set_key(mapping, "road.a_n", vehicle.road.a_n + values["a_change_n"])

An effect whose one parameter is one config key needs no methods: subclass
:class:`KeyEffect` and set ``key`` (e.g. ``key = "road.headwind_mps"``).

Typical magnitudes are what the synthetic-log generator hides by default
(``evgym synth-logs --effect NAME``); each says where it comes from.
"""

from __future__ import annotations

import copy
import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from evgym.errors import EvgymUserError
from evgym.vehicles.kind import vehicle_kind

__all__ = [
    "EFFECTS", "Effect", "EffectParam", "apply_effects", "effect_names", "get_effect",
    "KeyEffect", "map_batch_leaves", "register_effect", "remove_effects", "set_key", "stack_params",
    "vehicle_kind",
]


@dataclass(frozen=True)
class EffectParam:
    name: str
    unit: str
    lo: float
    hi: float
    typical: float
    kind: str = "absolute"  # "absolute" or "offset"
    neutral: float | None = 0.0  # value meaning "effect absent" (absolute kind)
    step: float | None = None  # finite-difference step; default 1 % of the bound span
    doc: str = ""
    # vehicle kinds the parameter acts on (None: every kind the effect applies to);
    # on another kind it moves nothing, so a diagnosis leaves it unfitted
    vehicles: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.kind not in ("absolute", "offset"):
            raise ValueError(f"EffectParam {self.name}: kind must be 'absolute' or 'offset'")
        if not self.lo < self.hi:
            raise ValueError(f"EffectParam {self.name}: lo must be below hi")
        if not self.lo <= self.typical <= self.hi:
            raise ValueError(f"EffectParam {self.name}: typical outside [lo, hi]")

    @property
    def fd_step(self) -> float:
        return self.step if self.step is not None else 0.01 * (self.hi - self.lo)

    def to_dict(self) -> dict:
        return {"name": self.name, "unit": self.unit, "lo": self.lo, "hi": self.hi,
                "typical": self.typical, "kind": self.kind, "neutral": self.neutral,
                "doc": self.doc, "vehicles": None if self.vehicles is None else
                list(self.vehicles)}

    def acts_on(self, vehicle) -> bool:
        return self.vehicles is None or vehicle_kind(vehicle) in self.vehicles


def set_key(mapping: dict, dotted: str, value: Any) -> None:
    """Set ``mapping['a']['b'] = value`` for ``dotted='a.b'`` (sections created)."""
    *heads, last = dotted.split(".")
    node = mapping
    for h in heads:
        node = node.setdefault(h, {})
    node[last] = float(value) if isinstance(value, (int, float)) and not isinstance(
        value, bool) else value


class Effect(ABC):
    """A named physical term; subclass, set the class attributes, implement write()."""

    name: ClassVar[str]
    summary: ClassVar[str] = ""
    params: ClassVar[tuple[EffectParam, ...]] = ()
    vehicles: ClassVar[tuple[str, ...]] = ("bev", "volt")
    driver: ClassVar[str] = "ambient_c"  # regime variable its residual follows (report plots)
    source: ClassVar[str] = ""  # where the typical magnitude comes from
    # what its held-out gap is measured on: "energy" (the cumulative energy error,
    # bev_calibration_from_can eq. 17; the Volt's fuel + battery), "battery energy"
    # or "fuel" (one part of it) or, for an effect that leaves the energy drawn
    # unchanged, the signal it moves (held-out RMS residual)
    gap_signal: ClassVar[str] = "energy"

    def applies_to(self, vehicle) -> bool:
        return vehicle_kind(vehicle) in self.vehicles

    def current(self, vehicle) -> dict[str, float]:
        """Values of the parameters in ``vehicle`` (offsets: 0)."""
        return {p.name: 0.0 for p in self.params}

    @abstractmethod
    def write(self, mapping: dict, vehicle, values: Mapping[str, float]) -> None:
        """Write ``values`` into the vehicle ``mapping`` (each effect names its keys)."""

    def check_values(self, values: Mapping[str, float], where: str = "") -> dict[str, float]:
        names = [p.name for p in self.params]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise EvgymUserError(f"{where}effect '{self.name}' has no parameter "
                                 f"{', '.join(map(repr, unknown))} "
                                 f"(parameters: {', '.join(names)})")
        out = self.typical()
        for p in self.params:
            if p.name in values:
                v = float(values[p.name])
                if not (p.lo <= v <= p.hi):
                    raise EvgymUserError(f"{where}effect '{self.name}': {p.name} = {v} {p.unit} "
                                         f"is outside its bounds [{p.lo}, {p.hi}]")
                out[p.name] = v
        return out

    def typical(self) -> dict[str, float]:
        return {p.name: p.typical for p in self.params}

    def neutral(self, vehicle) -> dict[str, float]:
        """Values with the effect absent (``None`` neutral: the vehicle's own value)."""
        cur = self.current(vehicle)
        return {p.name: (cur[p.name] if p.neutral is None or p.kind == "offset"
                         else p.neutral) for p in self.params}

    def to_dict(self) -> dict:
        return {"name": self.name, "summary": self.summary, "vehicles": list(self.vehicles),
                "driver": self.driver, "source": self.source, "gap_signal": self.gap_signal,
                "params": [p.to_dict() for p in self.params]}


class KeyEffect(Effect):
    """An effect of one parameter that is one vehicle-config key: ``key`` (dotted,
    e.g. ``"road.headwind_mps"``) is both where ``write`` puts the value and the
    attribute path ``current`` reads it from on the loaded vehicle."""

    key: ClassVar[str]

    def current(self, vehicle):
        value = vehicle
        for part in self.key.split("."):
            value = getattr(value, part)
        return {self.params[0].name: float(value)}

    def write(self, mapping, vehicle, values):
        set_key(mapping, self.key, values[self.params[0].name])


EFFECTS: dict[str, Effect] = {}


def register_effect(cls: type[Effect]) -> type[Effect]:
    """Class decorator: add an effect to the library under ``cls.name``."""
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"effect class {cls.__name__} needs a `name` that is an identifier")
    if name in EFFECTS and type(EFFECTS[name]) is not cls:
        raise ValueError(f"an effect named '{name}' is already registered")
    if not cls.params:
        raise ValueError(f"effect '{name}' declares no parameters")
    if issubclass(cls, KeyEffect) and (len(cls.params) != 1
                                       or not isinstance(getattr(cls, "key", None), str)):
        raise ValueError(f"KeyEffect '{name}' needs one parameter and a dotted config `key`")
    EFFECTS[name] = cls()
    return cls


def effect_names(vehicle=None) -> list[str]:
    """Registered effect names (those that apply to ``vehicle`` if given)."""
    return [n for n, e in EFFECTS.items() if vehicle is None or e.applies_to(vehicle)]


def get_effect(name: str) -> Effect:
    if name not in EFFECTS:
        import difflib

        close = difflib.get_close_matches(name, list(EFFECTS), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise EvgymUserError(f"unknown effect '{name}'{hint} (known: {', '.join(EFFECTS)})")
    return EFFECTS[name]


def apply_effects(mapping: Mapping, vehicle, values: Mapping[str, Mapping[str, float]]) -> dict:
    """A new vehicle mapping with each named effect written at the given values.

    ``vehicle`` is the parameter object built from ``mapping`` (offsets add to it).
    The input mapping is not modified.
    """
    out = copy.deepcopy(dict(mapping))
    for name, vals in values.items():
        eff = get_effect(name)
        if not eff.applies_to(vehicle):
            raise EvgymUserError(f"effect '{name}' does not apply to a {vehicle_kind(vehicle)} "
                                 f"vehicle (it applies to: {', '.join(eff.vehicles)})")
        full = {**eff.current(vehicle), **{k: float(v) for k, v in vals.items()}}
        eff.check_values(full)
        eff.write(out, vehicle, full)
    return out


def remove_effects(mapping: Mapping, vehicle, names) -> dict:
    """A new mapping with the named effects at their neutral values (absent)."""
    return apply_effects(mapping, vehicle, {n: get_effect(n).neutral(vehicle) for n in names})


def _machines(vehicle) -> tuple[str, ...]:
    return ("machine",) if vehicle_kind(vehicle) == "bev" else ("mga", "mgb")


# --------------------------------------------------------------------- road load


@register_effect
class AirDensityTemp(Effect):
    name = "air_density_temp"
    summary = "aerodynamic C follows air density with ambient temperature"
    params = (EffectParam("exponent", "-", 0.0, 3.0, typical=1.0, step=0.05,
                          doc="C ~ (density ratio)^exponent; 1 is dry-air physics"),)
    driver = "ambient_c"
    source = "bolt_bev_model_validated eqs. 16-18 (ideal gas: exponent 1)"

    def current(self, vehicle):
        r = vehicle.road
        return {"exponent": float(r.air_density_exponent) if r.air_density_correction else 0.0}

    def write(self, mapping, vehicle, values):
        set_key(mapping, "road.air_density_correction", True)
        set_key(mapping, "road.air_density_exponent", values["exponent"])


@register_effect
class RollingResistanceTemp(KeyEffect):
    name = "rolling_resistance_temp"
    key = "road.rolling_temp_coeff_per_c"
    summary = "rolling resistance (coast-down A) rises in the cold: tyre temperature and pressure"
    params = (EffectParam("coeff_per_c", "1/K", -0.02, 0.05, typical=0.008, step=0.0005,
                          doc="relative rise of A per K below the reference temperature"),)
    driver = "ambient_c"
    source = ("ISO 28580 temperature correction of tyre rolling resistance, "
              "K_t = 0.008 1/K for passenger-car tyres")


@register_effect
class Headwind(KeyEffect):
    name = "headwind"
    key = "road.headwind_mps"
    summary = "constant head wind (tail wind negative) adds to the air speed"
    params = (EffectParam("wind_mps", "m/s", -15.0, 15.0, typical=3.0, step=0.2,
                          doc="wind against the direction of travel"),)
    driver = "speed_mps"
    source = "ASSUMPTION: a light breeze, Beaufort 2 (1.6-3.3 m/s)"


@register_effect
class RoadGrade(KeyEffect):
    name = "road_grade"
    key = "road.grade_offset"
    summary = "a grade the log does not report (constant over the log)"
    params = (EffectParam("grade_offset", "-", -0.1, 0.1, typical=0.01, step=0.001,
                          doc="rise/run added to the logged grade"),)
    driver = "speed_mps"
    source = "ASSUMPTION: 1 %, a gentle slope left out of a log without altitude"


@register_effect
class RotatingMass(Effect):
    name = "rotating_mass"
    summary = "more equivalent rotating mass than the model assumes"
    params = (EffectParam("extra_fraction", "-", -0.03, 0.2, typical=0.03, kind="offset",
                          step=0.002, doc="added to the rotating-mass fraction"),)
    driver = "accel_mps2"
    source = "ASSUMPTION: 3 % more, the size of the Bolt paper's own 3 % allowance"

    def write(self, mapping, vehicle, values):
        set_key(mapping, "road.rotating_mass_fraction",
                vehicle.road.rotating_mass_fraction + values["extra_fraction"])


# --------------------------------------------------------------------- loads


@register_effect
class HvacLoad(Effect):
    name = "hvac_load"
    summary = ("cabin heater / AC electrical load growing with distance from a comfort "
               "band, and the heater's warm-up of a cabin colder than its set point")
    params = (
        EffectParam("heater_w_per_c", "W/K", 0.0, 1000.0, typical=170.0, step=5.0,
                    doc="heater power per K below the heater-off temperature"),
        EffectParam("ac_w_per_c", "W/K", 0.0, 1000.0, typical=100.0, step=5.0,
                    doc="AC power per K above the AC-on temperature"),
        EffectParam("warmup_j_per_k", "J/K", 0.0, 600000.0, typical=60000.0, step=2000.0,
                    doc="heat capacity warmed from the trip-start cabin temperature to the "
                        "set point (physics/auxiliaries.py)", vehicles=("bev",)),
    )
    driver = "ambient_c"
    source = ("bolt_bev_model_validated Fig. 10 trends (bolt.yaml: 170 W/K heat, 100 W/K AC); "
              "warm-up: ASSUMPTION 60 kJ/K, tau 5 min (cabin air ~3 kJ/K, trim and seats "
              "tens of kJ/K, the heater loop ~5-10 kJ/K)")

    def current(self, vehicle):
        a = vehicle.aux
        on = bool(a.hvac_enabled)
        return {"heater_w_per_c": float(a.heater_w_per_c) if on else 0.0,
                "ac_w_per_c": float(a.ac_w_per_c) if on else 0.0,
                "warmup_j_per_k": (float(a.cabin_heat_capacity_j_per_k)
                                   if on and self.params[2].acts_on(vehicle) else 0.0)}

    def write(self, mapping, vehicle, values):
        set_key(mapping, "aux.hvac_enabled", True)
        set_key(mapping, "aux.heater_w_per_c", values["heater_w_per_c"])
        set_key(mapping, "aux.ac_w_per_c", values["ac_w_per_c"])
        if self.params[2].acts_on(vehicle):
            # the warm-up is a BEV term (the Volt's heater rides on its coolant model):
            # on a Volt the parameter moves nothing and is not fitted. Its time constant
            # stays the vehicle's (aux.cabin_warmup_tau_s, an assumption): on the i3's
            # winter trips the fit hardly depends on it (120-600 s: the same held-out
            # heater energy within 0.3 % of the trip energy), so it is not fitted
            set_key(mapping, "aux.cabin_heat_capacity_j_per_k", values["warmup_j_per_k"])
        # a heater or AC the model did not have needs a rating to act up to
        for key, slope, span in (("heater_max_w", "heater_w_per_c", 60.0),
                                 ("ac_max_w", "ac_w_per_c", 30.0)):
            if values[slope] > 0 and getattr(vehicle.aux, key) <= 0:
                set_key(mapping, f"aux.{key}", values[slope] * span)
        if values["warmup_j_per_k"] > 0 and vehicle.aux.heater_max_w <= 0 \
                and values["heater_w_per_c"] <= 0:
            # ASSUMPTION: a 5 kW heater for a warm-up alone, a small car's PTC rating
            set_key(mapping, "aux.heater_max_w", 5000.0)


@register_effect
class AccessoryLoad(Effect):
    name = "accessory_load"
    summary = "constant electrical load the model does not count (12 V, lights, pumps)"
    params = (EffectParam("extra_w", "W", -500.0, 2000.0, typical=150.0, kind="offset",
                          step=10.0, doc="added to the accessory load"),)
    driver = "speed_mps"
    source = "ASSUMPTION: headlights and blower, ~150 W (bolt_bev_model_validated: 200 W base)"

    def write(self, mapping, vehicle, values):
        set_key(mapping, "aux.accessory_w", max(vehicle.aux.accessory_w + values["extra_w"],
                                                0.0))


# --------------------------------------------------------------------- drivetrain


@register_effect
class RegenCutoff(Effect):
    name = "regen_cutoff"
    summary = "regenerative braking fades out at a different low speed"
    params = (EffectParam("cutoff_speed_mps", "m/s", 0.0, 8.0, typical=2.78, neutral=None,
                          step=0.1, doc="no regeneration below this speed"),)
    driver = "speed_mps"
    source = "bev_calibration_from_can: the i-MiEV regenerates down to about 10 km/h"

    def current(self, vehicle):
        return {"cutoff_speed_mps": float(vehicle.regen.cutoff_speed_mps)}

    def write(self, mapping, vehicle, values):
        cut = values["cutoff_speed_mps"]
        set_key(mapping, "regen.cutoff_speed_mps", cut)
        set_key(mapping, "regen.full_speed_mps", max(vehicle.regen.full_speed_mps, cut))


@register_effect
class MachineLossScale(Effect):
    name = "machine_loss_scale"
    summary = "traction machine losses larger (or smaller) than the loss model"
    params = (EffectParam("extra_fraction", "-", -0.5, 3.0, typical=0.3, step=0.02,
                          doc="machine losses x (1 + extra_fraction)"),)
    driver = "speed_mps"
    source = "ASSUMPTION: 30 %, the spread between synthesized and measured maps"

    def current(self, vehicle):
        m = getattr(vehicle, _machines(vehicle)[0])
        return {"extra_fraction": float(m.loss_scale) - 1.0}

    def write(self, mapping, vehicle, values):
        for m in _machines(vehicle):
            set_key(mapping, f"{m}.loss_scale", 1.0 + values["extra_fraction"])


@register_effect
class GearboxLoss(KeyEffect):
    name = "gearbox_loss"
    key = "gearbox.extra_loss_fraction"
    summary = "gear mesh and bearing losses above the model's gear efficiency"
    params = (EffectParam("extra_loss_fraction", "-", 0.0, 0.2, typical=0.015, step=0.001,
                          doc="each gear's efficiency x (1 - extra_loss_fraction)"),)
    vehicles = ("bev",)
    driver = "speed_mps"
    source = ("ASSUMPTION: 1.5 points, the two-speed gearbox's +1 % of "
              "bolt_bev_model_validated plus oil churning in the cold")


# --------------------------------------------------------------------- battery


@register_effect
class BatteryResistanceGrowth(KeyEffect):
    name = "battery_resistance_growth"
    key = "battery.resistance_growth"
    summary = "aged cells: every equivalent-circuit resistance grows"
    params = (EffectParam("growth", "-", -0.5, 3.0, typical=0.3, step=0.02,
                          doc="resistances x (1 + growth)"),)
    driver = "batt_current_a"
    source = "ASSUMPTION: +30 %, typical of a pack near its end of first life"
    # the bus draws the same power; only the voltage sag (and a little current) change
    gap_signal = "batt_voltage_v"


@register_effect
class CapacityFade(KeyEffect):
    name = "capacity_fade"
    key = "battery.capacity_fade"
    summary = "aged cells: less capacity, so SOC falls faster"
    params = (EffectParam("fade", "-", 0.0, 0.5, typical=0.1, step=0.005,
                          doc="capacity x (1 - fade)"),)
    driver = "soc"
    source = "ASSUMPTION: 10 %, a pack at about 70 % of its warranty life"
    gap_signal = "soc"  # the same charge moves the SOC further


# --------------------------------------------------------------------- Volt engine


class _PenaltyScale(Effect):
    key: ClassVar[str]
    vehicles = ("volt",)
    source = "volt_gen2_energy_thesis Fig. 3.4 / 4.16 (volt_gen2.yaml magnitudes: scale 1)"

    def current(self, vehicle):
        p = vehicle.penalties
        on = bool(getattr(p, self.key.replace("_scale", "_enabled")))
        return {"scale": float(getattr(p, self.key)) if on else 0.0}

    def write(self, mapping, vehicle, values):
        set_key(mapping, f"penalties.{self.key.replace('_scale', '_enabled')}", True)
        set_key(mapping, f"penalties.{self.key}", values["scale"])


def _scale_param(doc):
    return (EffectParam("scale", "-", 0.0, 5.0, typical=1.0, step=0.05, doc=doc),)


@register_effect
class ColdStartPenalty(_PenaltyScale):
    name = "cold_start_penalty"
    key = "cold_start_scale"
    summary = "extra fuel while the coolant is cold (enrichment, cold-oil friction)"
    params = _scale_param("x the cold-start extra fuel of volt_gen2.yaml")
    driver = "coolant_c"


@register_effect
class CatalystHeatingPenalty(_PenaltyScale):
    name = "catalyst_heating_penalty"
    key = "catalyst_heating_scale"
    summary = "extra fuel (spark retard) until the catalyst lights off"
    params = _scale_param("x the catalyst-heating extra fuel of volt_gen2.yaml")
    driver = "catalyst_c"


@register_effect
class CrankingPenalty(_PenaltyScale):
    name = "cranking_penalty"
    key = "cranking_scale"
    summary = "fuel of each engine start (first-fire enrichment and run-up)"
    params = _scale_param("x the per-start fuel of volt_gen2.yaml")
    driver = "time_since_start_s"


@register_effect
class TransientFuelPenalty(_PenaltyScale):
    name = "transient_fuel_penalty"
    key = "transient_scale"
    summary = "extra fuel when the engine operating point moves (wall wetting, MVEM map)"
    params = _scale_param("x the transient penalty map")
    driver = "eng_speed_radps"


@register_effect
class AuxPumpSwitchSpike(KeyEffect):
    name = "aux_pump_switch_spike"
    key = "aux_pump.switch_spike_w"
    summary = "auxiliary-pump power surge after each mode switch (clutch fill)"
    params = (EffectParam("spike_w", "W", 0.0, 3000.0, typical=350.0, step=20.0,
                          doc="shaft power at the start of the spike"),)
    vehicles = ("volt",)
    driver = "mode"
    source = "ASSUMPTION of volt_gen2.yaml (350 W clutch-fill surge)"
    # with the logged engine commands replayed, an electrical load is drawn from the
    # battery; the fuel, and its noise, do not move
    gap_signal = "battery energy"


@register_effect
class CoolantHeatLoss(Effect):
    name = "coolant_heat_loss"
    summary = "engine coolant loses heat to ambient faster (or slower) than modelled"
    params = (EffectParam("extra_fraction", "-", -0.8, 4.0, typical=0.5, kind="offset",
                          step=0.05, doc="coolant heat-loss coefficient x (1 + extra)"),)
    vehicles = ("volt",)
    driver = "coolant_c"
    source = "ASSUMPTION: +50 %, e.g. grille shutters open or a wind-chilled engine bay"
    gap_signal = "coolant_c"  # fuel changes only through the cold-start penalty

    def write(self, mapping, vehicle, values):
        set_key(mapping, "coolant.convection_w_per_m2k",
                vehicle.coolant.convection_w_per_m2k * (1.0 + values["extra_fraction"]))


# ------------------------------------------------------------ batched parameters


def stack_params(objs: list) -> Any:
    """One parameter object whose differing numeric leaves are arrays over the batch.

    The physics is batched over a leading axis and broadcasts parameters, so B
    vehicles that differ only in some scalars run as one batch. Built with
    ``object.__setattr__`` on a copy so that scalar-only validation in
    ``__post_init__`` is not re-run on arrays (each object was validated alone).
    """
    import numpy as np

    first = objs[0]
    if not dataclasses.is_dataclass(first):
        vals = list(objs)
        if all(_same(v, vals[0]) for v in vals[1:]):
            return vals[0]
        if isinstance(vals[0], bool) or not isinstance(vals[0], (int, float)):
            raise ValueError(f"cannot batch differing non-numeric parameter values {vals[:3]}")
        return np.asarray(vals, dtype=float)
    out = copy.copy(first)
    for f in dataclasses.fields(first):
        object.__setattr__(out, f.name, stack_params([getattr(o, f.name) for o in objs]))
    return out


def map_batch_leaves(params, fn) -> Any:
    """A copy of a (stacked) parameter object with ``fn`` applied to every leaf that
    is a 1-D array over the batch; other leaves are shared, validation is not re-run
    (as in :func:`stack_params`)."""
    import numpy as np

    out = copy.copy(params)
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        if dataclasses.is_dataclass(v):
            v = map_batch_leaves(v, fn)
        elif isinstance(v, np.ndarray) and v.ndim == 1:
            v = fn(v)
        object.__setattr__(out, f.name, v)
    return out


def _same(a, b) -> bool:
    try:
        return bool(a == b)
    except ValueError:
        return False
