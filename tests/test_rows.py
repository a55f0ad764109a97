"""Row operations on batched states and demands (evgym.vehicles.rows)."""

import numpy as np
import pytest

from evgym.vehicles import StepDemand, load_vehicle
from evgym.vehicles.rows import map_rows, repeat_rows, scatter_rows, take_rows
from evgym.vehicles.volt import initial_state


@pytest.fixture
def state():
    s = initial_state(load_vehicle("volt"), 3, soc=0.5, temp_c=20.0)
    return s._replace(battery=s.battery._replace(soc=np.array([0.1, 0.2, 0.3])),
                      mode=np.array([0, 2, 4]))


def test_repeat_rows_is_row_major_and_keeps_the_structure(state):
    rep = repeat_rows(state, 2)
    assert type(rep) is type(state) and type(rep.battery) is type(state.battery)
    np.testing.assert_array_equal(rep.battery.soc, [0.1, 0.1, 0.2, 0.2, 0.3, 0.3])
    np.testing.assert_array_equal(rep.mode, [0, 0, 2, 2, 4, 4])
    assert rep.mode.dtype == state.mode.dtype
    assert all(np.asarray(a).shape[0] == 6 for a in (*rep.battery, *rep[1:]))


def test_take_rows_by_mask_index_and_slice(state):
    mask = np.array([True, False, True])
    np.testing.assert_array_equal(take_rows(state, mask).battery.soc, [0.1, 0.3])
    np.testing.assert_array_equal(take_rows(state, np.array([2, 0])).mode, [4, 0])
    np.testing.assert_array_equal(take_rows(state, slice(1, 2)).battery.soc, [0.2])


def test_demand_rows_keep_the_step_length():
    d = StepDemand(np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.zeros(2),
                   np.array([20.0, 25.0]), 0.5)
    rep = repeat_rows(d, 3)
    assert isinstance(rep, StepDemand) and rep.dt_s == 0.5
    np.testing.assert_array_equal(rep.v1_mps, [3.0, 3.0, 3.0, 4.0, 4.0, 4.0])
    one = take_rows(d, slice(1, 2))
    assert one.dt_s == 0.5 and one.ambient_c.tolist() == [25.0]
    doubled = map_rows(d, lambda a: 2.0 * a)
    assert doubled.v0_mps.tolist() == [2.0, 4.0] and doubled.dt_s == 0.5


def test_scatter_rows_replaces_rows_and_leaves_the_input_alone(state):
    new = repeat_rows(take_rows(state, slice(0, 1)), 2)
    new = new._replace(battery=new.battery._replace(soc=np.array([0.8, 0.9])))
    out = scatter_rows(state, np.array([0, 2]), new)
    np.testing.assert_array_equal(out.battery.soc, [0.8, 0.2, 0.9])
    np.testing.assert_array_equal(out.mode, [0, 2, 0])
    np.testing.assert_array_equal(state.battery.soc, [0.1, 0.2, 0.3])  # not changed
    np.testing.assert_array_equal(state.mode, [0, 2, 4])


def test_step_demand_rows_carry_a_given_climate_power():
    import numpy as np

    from evgym.vehicles.bev import StepDemand
    from evgym.vehicles.rows import concat_rows, repeat_rows, take_rows

    z = np.zeros(2)
    d = StepDemand(np.array([1.0, 2.0]), np.array([1.0, 2.0]), z, z, 1.0,
                   np.array([100.0, 200.0]))
    np.testing.assert_array_equal(repeat_rows(d, 2).hvac_w, [100.0, 100.0, 200.0, 200.0])
    np.testing.assert_array_equal(take_rows(d, [1]).hvac_w, [200.0])
    np.testing.assert_array_equal(concat_rows(d, d).hvac_w, [100.0, 200.0, 100.0, 200.0])
    assert repeat_rows(d._replace(hvac_w=None), 2).hvac_w is None
    with pytest.raises(ValueError, match="hvac_w"):
        concat_rows(d, d._replace(hvac_w=None))
