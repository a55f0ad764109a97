"""Validated YAML configuration (evgym.config, evgym.vehicles.loader).

docs/design.md: unknown keys (with a close-match hint), missing keys and out-of-range
values are errors that name the file and key; ``extends`` resolution; nothing a user
passes in is modified.
"""

from __future__ import annotations

import copy
import dataclasses
import re
import typing

import pytest
import yaml

from evgym.config import (
    ConfigError,
    configs_dir,
    describe,
    from_mapping,
    param,
    read_yaml,
    to_mapping,
)
from evgym.physics.battery import BatteryParams
from evgym.physics.road_load import RoadLoadParams
from evgym.vehicles import BEVParams, bundled_vehicle_names, load_vehicle, vehicle_from_mapping
from evgym.vehicles.loader import read_vehicle_mapping, resolve_vehicle_path

VEHICLES = configs_dir() / "vehicles"


def bolt_mapping() -> dict:
    return read_yaml(VEHICLES / "bolt.yaml")


def write_yaml(path, data) -> str:
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return str(path)


def load_error(tmp_path, data, name="car.yaml") -> str:
    path = write_yaml(tmp_path / name, data)
    with pytest.raises(ConfigError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert path in msg, f"message does not name the file: {msg}"
    return msg


# ------------------------------------------------------------ bundled ----------


@pytest.mark.parametrize("name", [n for n in bundled_vehicle_names() if not n.startswith("_")])
def test_every_bundled_vehicle_loads(name):
    params = load_vehicle(name)
    assert dataclasses.is_dataclass(params)
    assert params.name


def test_a_variant_without_a_name_is_named_after_its_file(tmp_path):
    path = tmp_path / "heavy_bolt.yaml"
    path.write_text("extends: bolt\nroad:\n  mass_kg: 1800\n")
    heavy = load_vehicle(path)
    assert heavy.name == "heavy_bolt" and heavy.road.mass_kg == 1800.0
    path.write_text("extends: bolt\nname: mine\n")
    assert load_vehicle(path).name == "mine"  # a name given is kept


def test_bundled_bolts():
    assert {"bolt", "bolt_2speed"} <= set(bundled_vehicle_names())
    bolt = load_vehicle("bolt")
    assert isinstance(bolt, BEVParams) and bolt.name == "bolt" and bolt.n_gears == 1
    for alias in ("bolt2", "BOLT_2SPEED", "bolt2speed", VEHICLES / "bolt_2speed.yaml"):
        two = load_vehicle(alias)
        assert two.name == "bolt_2speed"
    assert two.gearbox.ratios == (11.16, 6.46) and two.gearbox.extra_mass_kg == 15.0
    # everything else is inherited from bolt.yaml
    assert two.battery == bolt.battery and two.road == bolt.road
    assert two.machine == bolt.machine and two.aux == bolt.aux
    assert two.gearbox.wheel_radius_m == bolt.gearbox.wheel_radius_m
    # frozen
    with pytest.raises(dataclasses.FrozenInstanceError):
        bolt.name = "x"  # type: ignore[misc]


def test_unknown_vehicle_name_hint():
    with pytest.raises(ConfigError, match=r"unknown vehicle 'blot'.*did you mean 'bolt'"):
        load_vehicle("blot")
    with pytest.raises(ConfigError, match="not found"):
        load_vehicle("no_such_file.yaml")


def test_round_trip_through_mapping():
    bolt = load_vehicle("bolt")
    again = vehicle_from_mapping({"type": "bev", **to_mapping(bolt)})
    assert again == bolt


def test_describe_lists_dotted_keys_with_units():
    rows = {r["key"]: r for r in describe(BEVParams)}
    assert rows["battery.r0_cell_ohm"]["unit"] == "ohm"
    assert rows["road.mass_kg"]["lo"] == 100.0


# ------------------------------------------------------------ errors ----------


def test_unknown_key_names_file_dotted_key_and_hint(tmp_path):
    data = bolt_mapping()
    data["battery"]["r0_cel_ohm"] = data["battery"].pop("r0_cell_ohm")
    msg = load_error(tmp_path, data)
    assert "unknown key 'battery.r0_cel_ohm'" in msg
    assert "did you mean 'r0_cell_ohm'?" in msg


def test_unknown_top_level_key_hint(tmp_path):
    data = bolt_mapping()
    data["gearbx"] = data.pop("gearbox")
    msg = load_error(tmp_path, data)
    assert "unknown key 'gearbx'" in msg and "did you mean 'gearbox'?" in msg


def test_unknown_key_without_close_match(tmp_path):
    data = bolt_mapping()
    data["road"]["zzz_qqq"] = 1.0
    msg = load_error(tmp_path, data)
    assert "unknown key 'road.zzz_qqq'" in msg and "did you mean" not in msg
    assert "valid keys:" in msg and "mass_kg" in msg


@pytest.mark.parametrize(("section", "key"), [("road", "mass_kg"), ("machine", "peak_torque_nm"),
                                              ("battery", "n_series")])
def test_missing_key(tmp_path, section, key):
    data = bolt_mapping()
    del data[section][key]
    msg = load_error(tmp_path, data)
    assert f"missing required key '{section}.{key}'" in msg


def test_missing_section(tmp_path):
    data = bolt_mapping()
    del data["battery"]
    assert "missing required key 'battery'" in load_error(tmp_path, data)


@pytest.mark.parametrize(("section", "key", "value"), [
    ("machine", "peak_torque_nm", -5.0),
    ("road", "mass_kg", 1e6),
    ("battery", "emissivity", 1.5),
    ("regen", "soc_max", -0.1),
    ("battery", "n_series", 0),
])
def test_out_of_range(tmp_path, section, key, value):
    data = bolt_mapping()
    data[section][key] = value
    msg = load_error(tmp_path, data)
    assert f"key '{section}.{key}'" in msg and "out of range" in msg
    assert re.search(r"\[[-\d.e+]+, [-\d.e+inf]+\]", msg), msg


def test_out_of_range_list_item(tmp_path):
    data = bolt_mapping()
    data["battery"]["ocv_cell_v"][3] = 9.0
    msg = load_error(tmp_path, data)
    assert "key 'battery.ocv_cell_v[3]'" in msg and "out of range" in msg


@pytest.mark.parametrize(("section", "key", "value", "expect"), [
    ("road", "mass_kg", "heavy", "must be a number"),
    ("road", "mass_kg", True, "must be a number"),
    ("battery", "n_series", 96.5, "must be an integer"),
    ("road", "air_density_correction", 1, "must be true or false"),
    ("battery", "ocv_soc", 0.5, "must be a list"),
    ("gearbox", "ratios", [7.05, "x"], "must be a number"),
])
def test_wrong_type(tmp_path, section, key, value, expect):
    data = bolt_mapping()
    data[section][key] = value
    msg = load_error(tmp_path, data)
    assert f"key '{section}.{key}" in msg and expect in msg


def test_wrong_type_section_and_name(tmp_path):
    data = bolt_mapping()
    data["road"] = 5
    assert "key 'road' must be a mapping" in load_error(tmp_path, data)
    data = bolt_mapping()
    data["name"] = 7
    assert "key 'name' must be a string" in load_error(tmp_path, data)


def test_non_finite_value(tmp_path):
    path = tmp_path / "nan.yaml"
    text = (VEHICLES / "bolt.yaml").read_text(encoding="utf-8")
    text = text.replace("mass_kg: 1705.0", "mass_kg: .nan")
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=r"road\.mass_kg' must be finite"):
        load_vehicle(path)


def test_cross_field_check_names_section(tmp_path):
    data = bolt_mapping()
    data["battery"]["cell_v_min"] = 4.3
    msg = load_error(tmp_path, data)
    assert "battery" in msg and "cell_v_min must be below cell_v_max" in msg


def test_invalid_yaml_and_top_level(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("road: [1, 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_vehicle(bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_vehicle(lst)


# ------------------------------------------------------------ type ----------


def test_type_missing_or_unknown(tmp_path):
    data = bolt_mapping()
    del data["type"]
    msg = load_error(tmp_path, data)
    assert "missing required key 'type'" in msg and "bev" in msg
    data = bolt_mapping()
    data["type"] = "bevv"
    msg = load_error(tmp_path, data)
    assert "'bevv' is not a vehicle type" in msg and "did you mean 'bev'?" in msg
    with pytest.raises(ConfigError, match="missing required key 'type'"):
        vehicle_from_mapping({"name": "x"})


# ------------------------------------------------------------ extends ----------


def test_extends_bundled_name(tmp_path):
    child = {"extends": "bolt", "name": "heavy_bolt", "road": {"mass_kg": 2000.0}}
    params = load_vehicle(write_yaml(tmp_path / "heavy.yaml", child))
    bolt = load_vehicle("bolt")
    assert params.name == "heavy_bolt" and params.road.mass_kg == 2000.0
    # deep merge: the rest of the section is the parent's
    assert params.road.a_n == bolt.road.a_n
    assert params.battery == bolt.battery


def test_extends_relative_path_chain(tmp_path):
    write_yaml(tmp_path / "base.yaml", bolt_mapping())
    write_yaml(tmp_path / "mid.yaml", {"extends": "base.yaml", "name": "mid",
                                       "aux": {"accessory_w": 300.0}})
    write_yaml(tmp_path / "top.yaml", {"extends": "mid.yaml", "name": "top",
                                       "gearbox": {"ratios": [8.0], "efficiencies": [0.98]}})
    top = load_vehicle(tmp_path / "top.yaml")
    assert top.name == "top" and top.aux.accessory_w == 300.0
    assert top.gearbox.ratios == (8.0,) and top.gearbox.wheel_radius_m == 0.323
    mapping = read_vehicle_mapping(tmp_path / "top.yaml")
    assert "extends" not in mapping


def test_extends_error_in_child_names_child_file(tmp_path):
    child = {"extends": "bolt", "road": {"mas_kg": 2000.0}}
    msg = load_error(tmp_path, child, name="child.yaml")
    assert "unknown key 'road.mas_kg'" in msg and "did you mean 'mass_kg'?" in msg


def test_extends_cycle_detected(tmp_path):
    write_yaml(tmp_path / "a.yaml", {"extends": "b.yaml", "name": "a"})
    write_yaml(tmp_path / "b.yaml", {"extends": "a.yaml", "name": "b"})
    with pytest.raises(ConfigError, match="extends.*cycle"):
        load_vehicle(tmp_path / "a.yaml")
    write_yaml(tmp_path / "self.yaml", {"extends": "self.yaml", "name": "s"})
    with pytest.raises(ConfigError, match="cycle"):
        load_vehicle(tmp_path / "self.yaml")


def test_extends_unknown_parent(tmp_path):
    write_yaml(tmp_path / "orphan.yaml", {"extends": "bolt_3speed", "name": "o"})
    with pytest.raises(ConfigError, match="unknown vehicle 'bolt_3speed'.*did you mean"):
        load_vehicle(tmp_path / "orphan.yaml")


@pytest.mark.parametrize("parent", ["bolt_3speed", "nothere.yaml"])
def test_extends_error_names_extending_file(tmp_path, parent):
    path = write_yaml(tmp_path / "orphan.yaml", {"extends": parent, "name": "o"})
    with pytest.raises(ConfigError) as exc:
        load_vehicle(path)
    assert path in str(exc.value) and "extends" in str(exc.value)


def test_resolve_vehicle_path():
    assert resolve_vehicle_path("bolt") == VEHICLES / "bolt.yaml"
    assert resolve_vehicle_path("bolt2") == VEHICLES / "bolt_2speed.yaml"


# ------------------------------------------------------------ purity ----------


def test_from_mapping_does_not_modify_input():
    data = bolt_mapping()
    frozen = copy.deepcopy(data)
    params = vehicle_from_mapping(data, source="test")
    assert data == frozen
    body = {k: v for k, v in data.items() if k != "type"}
    body_frozen = copy.deepcopy(body)
    from_mapping(BEVParams, body, source="test")
    assert body == body_frozen
    # the result does not alias the input lists
    data["battery"]["ocv_cell_v"][0] = 0.0
    assert params.battery.ocv_cell_v[0] == 3.00
    # and failing validation leaves the input alone too
    bad = copy.deepcopy(frozen)
    bad["road"]["mass_kg"] = -1.0
    bad_frozen = copy.deepcopy(bad)
    with pytest.raises(ConfigError):
        vehicle_from_mapping(bad)
    assert bad == bad_frozen


def test_extends_does_not_modify_parent_mapping(tmp_path):
    child = {"extends": "bolt", "road": {"mass_kg": 2000.0}}
    write_yaml(tmp_path / "c.yaml", child)
    load_vehicle(tmp_path / "c.yaml")
    assert load_vehicle("bolt").road.mass_kg == 1705.0


def test_from_mapping_component_level():
    road = from_mapping(RoadLoadParams, {"a_n": 100.0, "b_n_per_mps": 1.0,
                                         "c_n_per_mps2": 0.4, "mass_kg": 1500})
    assert road.mass_kg == 1500.0 and isinstance(road.mass_kg, float)
    assert road.rotating_mass_fraction == 0.03  # default
    with pytest.raises(ConfigError, match=r"<mapping>: unknown key 'masss_kg'.*'mass_kg'"):
        from_mapping(RoadLoadParams, {"masss_kg": 1.0})
    with pytest.raises(ConfigError, match="must be a mapping"):
        from_mapping(BatteryParams, [1, 2])  # type: ignore[arg-type]


@pytest.mark.parametrize(("base", "change", "expect"), [
    ("bolt", {"type": ["bev"]}, "key 'type' = ['bev'] is not a vehicle type"),
    ("bolt", {"road": {"mass_kg": 10 ** 400}}, "key 'road.mass_kg' must be finite"),
    ("bolt", {"battery": {"rc_soc": [0.0, 0.5, 0.2, 0.1, 0.8, 1.0]}},
     "rc_soc must be strictly increasing"),
    ("volt_gen2", {"engine": {"wot_torque_nm": [10.0] * 14}},
     "the transient penalty map has no cells"),
    ("volt_gen2", {"charge_sustaining": {"target_soc": 0.99}},
     "target_soc (0.99) must lie inside the battery's usable window"),
    ("volt_gen2", {"charge_sustaining": {"target_soc": 0.1}},
     "target_soc (0.1) must lie inside"),
])
def test_inconsistent_values_are_refused_at_load(tmp_path, base, change, expect):
    data = {"extends": base, **change}
    assert expect in load_error(tmp_path, data)


def test_a_huge_value_is_not_echoed_whole(tmp_path):
    msg = load_error(tmp_path, {"extends": "bolt", "road": {"mass_kg": 10 ** 400}})
    assert "key 'road.mass_kg' must be finite" in msg
    assert "(401 characters)" in msg and len(msg) < 400
    assert "1000000" in msg  # its start is still shown
    from evgym.config import shown

    assert shown(1.5) == "1.5" and shown([0.1] * 3) == "[0.1, 0.1, 0.1]"


def test_a_file_that_is_not_utf8_names_itself(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"extends: bolt\nname: \xff\n")
    with pytest.raises(ConfigError, match=r"latin1\.yaml: not a UTF-8 text file"):
        load_vehicle(path)


# --------------------------------------------------------------------------- schema forms
# Choices, unions and a field's own check: the forms the training configuration
# (evgym.agents.training.config) needs, checked by the same from_mapping.


@dataclasses.dataclass(frozen=True)
class _Inner:
    clip: float = 1.0


def _positive_or_lin(v):
    if isinstance(v, str) and v.startswith("lin_"):
        return None
    if isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0:
        return None
    return "a positive number or 'lin_<number>'"


@dataclasses.dataclass(frozen=True)
class _Schema:
    mode: typing.Literal["env", "soc-dense"] = "env"
    switch: bool | _Inner | None = None
    extra: dict | None = None
    rate: typing.Any = param(1.0, check=_positive_or_lin)


def test_literal_names_the_choices_with_a_hint():
    assert from_mapping(_Schema, {"mode": "soc-dense"}).mode == "soc-dense"
    with pytest.raises(ConfigError) as exc:
        from_mapping(_Schema, {"mode": "soc_dense"}, source="t.yaml", prefix="sec")
    assert str(exc.value) == ("t.yaml: key 'sec.mode' must be one of env, soc-dense, got "
                              "'soc_dense'; did you mean 'soc-dense'?")


def test_union_takes_the_member_of_the_values_shape():
    assert from_mapping(_Schema, {"switch": True}).switch is True
    assert from_mapping(_Schema, {"switch": {"clip": 2}}).switch == _Inner(clip=2.0)
    assert from_mapping(_Schema, {"switch": None}).switch is None
    with pytest.raises(ConfigError, match=r"t\.yaml: unknown key 'switch\.clp' for _Inner; "
                                          r"did you mean 'clip'"):
        from_mapping(_Schema, {"switch": {"clp": 2}}, source="t.yaml")
    with pytest.raises(ConfigError) as exc:
        from_mapping(_Schema, {"switch": 5}, source="t.yaml")
    assert str(exc.value) == ("t.yaml: key 'switch' must be true or false, or a mapping of "
                              "_Inner fields, or null, got 5")


def test_mapping_type_and_a_fields_own_check():
    assert from_mapping(_Schema, {"extra": {"a": 1}}).extra == {"a": 1}
    with pytest.raises(ConfigError, match=r"key 'extra' must be a mapping, got \[1\]"):
        from_mapping(_Schema, {"extra": [1]}, source="t.yaml")
    assert from_mapping(_Schema, {"rate": "lin_3e-4"}).rate == "lin_3e-4"  # kept as given
    with pytest.raises(ConfigError) as exc:
        from_mapping(_Schema, {"rate": -1}, source="t.yaml")
    assert str(exc.value) == ("t.yaml: key 'rate' must be a positive number or "
                              "'lin_<number>', got -1")
