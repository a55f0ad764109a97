"""evgym.vehicles.kind: the one vehicle_kind and the one vehicle_params of the package
(the envs, the platoon and the evaluation harness load and check vehicles with it)."""

from __future__ import annotations

import pytest

from evgym.config import ConfigError
from evgym.vehicles.bev import BEVParams
from evgym.vehicles.kind import vehicle_kind, vehicle_params
from evgym.vehicles.loader import load_vehicle
from evgym.vehicles.volt import VoltParams


@pytest.mark.parametrize("name, kind, cls", [("bolt", "bev", BEVParams),
                                             ("bolt2", "bev", BEVParams),
                                             ("volt", "volt", VoltParams)])
def test_bundled_vehicles_load_and_have_their_kind(name, kind, cls):
    params = vehicle_params(name)
    assert type(params) is cls and vehicle_kind(params) == kind
    assert vehicle_params(name, kinds=(kind,)) == params
    assert vehicle_params(params) is params  # a parameter object is taken as it is


def test_a_vehicle_of_another_kind_is_refused_by_name():
    with pytest.raises(ValueError, match=r"vehicle 'bolt' is a BEVParams, not a Volt-type "
                                         r"plug-in hybrid \(VoltParams\)"):
        vehicle_params("bolt", kinds=("volt",))
    volt = load_vehicle("volt")
    with pytest.raises(ValueError, match=r"vehicle 'volt_gen2' is a VoltParams, not a "
                                         r"battery-electric vehicle \(BEVParams\)"):
        vehicle_params(volt, kinds=("bev",))


def test_unknown_kinds_and_non_vehicles_are_refused():
    with pytest.raises(ValueError, match="kinds must name one or more of bev, volt"):
        vehicle_params("bolt", kinds=("truck",))
    with pytest.raises(ValueError, match="kinds must name one or more"):
        vehicle_params("bolt", kinds=())
    with pytest.raises(TypeError, match="dict is not a vehicle of evgym"):
        vehicle_kind({"name": "bolt"})
    with pytest.raises(ConfigError, match="nope"):
        vehicle_params("nope")
