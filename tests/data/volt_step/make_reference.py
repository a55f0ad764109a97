"""Write reference.npz: volt_step outputs on random states, demands and controls.

Recorded once with the numpy implementation of the Volt step (commit 1a6693f, before
the step was compiled); tests/test_volt_compiled.py holds the compiled step to it.
Re-recorded once when the physics changed: a machine at zero torque gates its
inverter off or holds zero torque with the d-axis current its back-EMF needs
(evgym.physics.inverter.zero_torque_losses_w_k). Against the earlier file only rows
with a machine at zero torque or in EV2 (whose loss-minimising split sees the same
losses) changed (66-76 of 256 per case), and only in the machine/inverter losses
and what follows from them (battery power, current, voltage, loss, SOC, temperature,
refused charge), besides one EV2 row's MGA torque (the split's new optimum).
Re-recorded again for the rest of issue 24's physics: the transient map built from
ramps (evgym.physics.engine), the ECU's catalyst-heating speed floor and the
calibrated thermal-penalty magnitudes (configs/vehicles/volt_gen2.yaml). Against
the file before, 140 of 256 rows changed (shared, 1 s), in the engine operating
point of rows with the catalyst below light-off, the fuel and penalty fields, the
coolant and catalyst temperatures that follow the fuel, and in those rows' drive
unit torques, losses and battery fields.
Run from the repository root: ``python tests/data/volt_step/make_reference.py``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from evgym.discrepancy.effects import stack_params
from evgym.physics.battery import BatteryState
from evgym.vehicles.bev import StepDemand
from evgym.vehicles.loader import load_vehicle
from evgym.vehicles.volt import VoltControls, VoltState, volt_step

N = 256  # rows: every mode, engine on/off, cold/warm, traction/braking
N_SETS = 4  # parameter sets of the batched-parameter case (N / N_SETS rows each)


def cases(seed: int = 0):
    """(inputs dict) of the random rows."""
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(0.0, 38.0, N)
    v0[:16] = 0.0
    v1 = np.clip(v0 + rng.uniform(-4.0, 3.5, N), 0.0, None)
    v1[:8] = 0.0
    return dict(
        v0=v0, v1=v1, grade=rng.uniform(-0.06, 0.06, N), ambient=rng.uniform(-15.0, 38.0, N),
        soc=rng.uniform(0.12, 0.95, N), v1_v=rng.uniform(-1.0, 1.0, N),
        v2_v=rng.uniform(-1.0, 1.0, N), batt_temp=rng.uniform(-10.0, 40.0, N),
        prev_mode=rng.integers(0, 5, N), engine_on=rng.random(N) < 0.5,
        engine_speed=rng.uniform(0.0, 560.0, N), engine_torque=rng.uniform(0.0, 130.0, N),
        coolant=rng.uniform(-10.0, 100.0, N), catalyst=rng.uniform(-10.0, 700.0, N),
        time_since_switch=rng.choice([0.0, 0.5, 2.0, 1e3], N),
        mode=rng.integers(0, 5, N), power=rng.uniform(0.0, 80e3, N) * (rng.random(N) < 0.9),
        regen=rng.uniform(0.0, 1.0, N))


def inputs(x, dt: float = 1.0):
    """(state, demand, controls) of the rows ``x``."""
    state = VoltState(
        battery=BatteryState(soc=x["soc"], v1_v=x["v1_v"], v2_v=x["v2_v"], temp_c=x["batt_temp"]),
        mode=x["prev_mode"], engine_on=x["engine_on"],
        engine_speed_radps=np.where(x["engine_on"], x["engine_speed"], 0.0),
        engine_torque_nm=x["engine_torque"], coolant_c=x["coolant"], catalyst_c=x["catalyst"],
        time_since_switch_s=x["time_since_switch"])
    demand = StepDemand(x["v0"], x["v1"], x["grade"], x["ambient"], dt)
    controls = VoltControls(mode=x["mode"], engine_power_w=x["power"], regen_fraction=x["regen"])
    return state, demand, controls


def run(p, x, dt: float = 1.0):
    return volt_step(p, *inputs(x, dt))


def batched_params(p):
    """N_SETS perturbed parameter sets, stacked, each repeated over N / N_SETS rows."""
    sets = []
    for k in range(N_SETS):
        sets.append(dataclasses.replace(
            p, road=dataclasses.replace(p.road, mass_kg=p.road.mass_kg * (1 + 0.04 * k)),
            battery=dataclasses.replace(p.battery, capacity_fade=0.05 * k),
            mga=dataclasses.replace(p.mga, loss_scale=1.0 + 0.1 * k),
            penalties=dataclasses.replace(p.penalties, transient_scale=1.0 + 0.5 * k),
            aux_pump=dataclasses.replace(p.aux_pump, switch_spike_w=300.0 + 100.0 * k)))
    return stack_params([sets[i * N_SETS // N] for i in range(N)])


def outputs(p) -> dict:
    x = cases()
    out = {f"in/{k}": v for k, v in x.items()}
    for tag, params in (("shared", p), ("batched", batched_params(p))):
        for dt in (1.0, 0.1):
            res, nxt = run(params, x, dt)
            for k, v in res._asdict().items():
                out[f"{tag}/{dt}/res/{k}"] = np.asarray(v)
            for k, v in nxt.battery._asdict().items():
                out[f"{tag}/{dt}/state/battery.{k}"] = np.asarray(v)
            for k, v in nxt._asdict().items():
                if k != "battery":
                    out[f"{tag}/{dt}/state/{k}"] = np.asarray(v)
    return out


if __name__ == "__main__":
    np.savez_compressed(Path(__file__).with_name("reference.npz"), **outputs(load_vehicle("volt")))
