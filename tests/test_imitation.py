"""DAgger imitation of the Volt DP as a PPO start (agents/imitation.py), the critic
warm-up, and the SOC-pricing training rewards (soc-dense, soc-costate)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from evgym.agents import imitation  # noqa: E402
from evgym.agents import train as tr  # noqa: E402
from evgym.agents.dp import COSTATE_BAND, dp_volt_cs  # noqa: E402
from evgym.agents.training.envs import make_sb3_vec_env  # noqa: E402
from evgym.config import ConfigError  # noqa: E402
from evgym.cycles import load_cycle  # noqa: E402
from evgym.envs.bev_env import ENERGY_UNIT_J  # noqa: E402
from evgym.vehicles.loader import load_vehicle  # noqa: E402

VOLT = "evgym/VoltPHEV-v0"


@pytest.fixture(scope="module")
def wltc_head_csv(tmp_path_factory):
    """The first 300 s of WLTC 3b as a speed trace (a DP on it takes a few seconds)."""
    c = load_cycle("wltc3b")
    path = tmp_path_factory.mktemp("cycles") / "wltc_head.csv"
    rows = "\n".join(f"{t:.1f},{v:.4f}" for t, v in zip(c.time_s[:301], c.speed_mps[:301],
                                                         strict=True))
    path.write_text("time_s,speed_mps\n" + rows + "\n")
    return path


def test_windows_are_slices_of_the_cycle_from_time_zero():
    udds = load_cycle("udds")
    wins = imitation.windows(udds, 300, 500)
    assert [w.name for w in wins] == ["udds_0", "udds_500", "udds_1000"]
    for s0, w in zip((0, 500, 1000), wins, strict=True):
        assert w.time_s[0] == 0.0 and w.time_s[-1] == pytest.approx(300.0)
        np.testing.assert_array_equal(w.speed_mps, udds.speed_mps[s0:s0 + 301])
    half = imitation.windows(udds.resample(0.5), 300, 500)  # lengths in seconds, not samples
    assert [w.name for w in half] == ["udds_0", "udds_500", "udds_1000"]
    assert half[1].time_s[-1] == pytest.approx(300.0) and half[1].time_s.size == 601


def test_soft_targets():
    y = imitation.soft_targets(np.array([[1.0, 1.2, 3.0], [5.0, 5.0, 5.0]]), 0.2)
    np.testing.assert_allclose(y.sum(axis=1), 1.0)
    np.testing.assert_allclose(y[0, :2] / y[0, 0], [1.0, np.exp(-1.0)])
    np.testing.assert_allclose(y[1], 1.0 / 3.0)


@pytest.mark.parametrize(("pre", "env_id", "algo", "kwargs", "match"), [
    ({"rounds": 2, "windw_s": 100}, VOLT, "ppo", {"action_mode": "control"},
     r"unknown key\(s\) \['windw_s'\]; valid: window_s"),
    ({"rounds": -1}, VOLT, "ppo", {"action_mode": "control"}, r"rounds must be an integer >= 0"),
    ({"temperature_g": 0}, VOLT, "ppo", {"action_mode": "control"}, r"a number > 0"),
    ({"window_s": 60}, VOLT, "ppo", {"action_mode": "control"}, r"must exceed the 60 s"),
    ({}, VOLT, "ppo", {"action_mode": "mode+power"}, r"action_mode 'control'.*'mode\+power'"),
    ({}, VOLT, "ppo", {"action_mode": "control", "cold_start": True}, r"cold_start must be false"),
    ({}, VOLT, "dqn", {"action_mode": "control"}, r"with --algo ppo or sac, not .* with dqn"),
    ({}, VOLT, "sac", {"action_mode": "control"},
     r"with sac needs env_kwargs.action_mode 'continuous'.*got 'control'"),
    ({}, "evgym/Bolt2Speed-v0", "ppo", {}, r"for evgym/VoltPHEV-v0"),
    ("yes", VOLT, "ppo", {"action_mode": "control"}, r"must be a mapping"),
    ({}, VOLT, "ppo", {"action_mode": "control", "ambient_c": [0.0, 30.0]},
     r"one ambient temperature"),
    ({}, VOLT, "ppo", {"action_mode": "control", "norm": True}, r"normalize.norm_obs false"),
])
def test_pretrain_config_errors(pre, env_id, algo, kwargs, match):
    kwargs = dict(kwargs)
    norm_obs = kwargs.pop("norm", False)
    with pytest.raises(ConfigError, match=match):
        imitation.check_pretrain(pre, env_id, algo, kwargs, "pretrain", norm_obs=norm_obs)


def test_pretrain_defaults():
    out = imitation.check_pretrain(True, VOLT, "ppo", {"action_mode": "control"}, "p")
    assert out == imitation.PRETRAIN_DEFAULTS
    assert imitation.check_pretrain(None, VOLT, "ppo", {}, "p") == {}


def _episode_rewards(reward: str, cycle_csv, actions):
    """Per-step training rewards and (fuel + switch + unmet) reward terms over one
    whole episode of the adapter, and the reward transform."""
    venv = make_sb3_vec_env(VOLT, 1, {"action_mode": "control", "cycles": [str(cycle_csv)],
                                         "init_soc": 0.172},
                               info_keys=("soc", "rewards"), reward=reward)
    venv.reset()
    got, terms, socs = [], [], []
    for a in actions:
        _, r, done, infos = venv.step(np.array([a]))
        got.append(float(r[0]))
        t = infos[0]["rewards"]
        terms.append(t["fuel"] + t["switch"] + t["unmet"])
        socs.append(float(infos[0]["soc"]))
        if done[0]:
            break
    return got, terms, socs, venv.reward_transform


@pytest.mark.parametrize("reward", ["soc-dense", "soc-costate"])
def test_soc_rewards_sum_to_fuel_plus_the_soc_value_change(reward, wltc_head_csv):
    """Summed over an episode: -(fuel + switch + unmet) + V(soc_end) - V(soc_0), with V
    linear at the J1711 price (soc-dense) or, for soc-costate, the DP's costate on the
    training cycle x (1 + band) below the target and (1 - band) above it."""
    # EV first (SOC falls below the target), then HER at 60 kW (it rises above it)
    actions = [0] * 60 + [2 + 2 * 11 + 8] * 400
    got, terms, socs, transform = _episode_rewards(reward, wltc_head_csv, actions)
    assert min(socs) < 0.17 < max(socs)
    soc0, soc_end = 0.172, socs[-1]
    volt = load_vehicle("volt")
    fuel_j_per_g = volt.engine.fuel_lhv_j_per_kg * 1e-3
    if reward == "soc-dense":
        # nominal energy / the 0.30 CS efficiency, in reward units
        per_soc = volt.battery.nominal_energy_wh * 3600.0 / 0.30 / ENERGY_UNIT_J

        def value(s):
            return per_soc * s
    else:
        dp = dp_volt_cs(volt, load_cycle(str(wltc_head_csv)))
        assert transform.costate_g_per_soc == pytest.approx(dp.costate_g_per_soc, rel=1e-12)
        per_soc = dp.costate_g_per_soc * fuel_j_per_g / ENERGY_UNIT_J

        def value(s):
            d = s - 0.17
            return per_soc * d * (1 + COSTATE_BAND if d < 0 else 1 - COSTATE_BAND)
    assert sum(got) == pytest.approx(sum(terms) + value(soc_end) - value(soc0), rel=1e-5)
    # step by step: the SOC term is the change of V over the step
    prev = np.array([soc0, *socs[:-1]])
    step_v = np.array([value(b) - value(a) for a, b in zip(prev, socs, strict=True)])
    np.testing.assert_allclose(np.array(got) - np.array(terms), step_v, rtol=1e-4, atol=1e-4)


def test_critic_warmup_freezes_the_actor_only(wltc_head_csv):
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    venv = make_sb3_vec_env(VOLT, 2, {"action_mode": "control",
                                         "cycles": [str(wltc_head_csv)]})
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=2, seed=0,
                policy_kwargs={"net_arch": [8, 8]}, device="cpu")
    snaps = []

    def flat(params):
        return np.concatenate([q.detach().numpy().ravel().copy() for q in params])

    class Snap(BaseCallback):
        def _on_rollout_start(self):
            pol = self.model.policy
            snaps.append((flat(imitation.actor_parameters(pol)),
                          flat(pol.mlp_extractor.value_net.parameters())))

        def _on_step(self):
            return True

    logs = []
    # rollouts of 64 steps: frozen through the update after rollout 1 (64 < 128),
    # trainable from the update after rollout 2
    model.learn(64 * 4, callback=[imitation.CriticWarmup(128, logs.append), Snap()])
    (a0, v0), (a1, v1), (a2, _), _ = snaps  # at the start of rollouts 1..4
    np.testing.assert_array_equal(a0, a1)  # update 1: actor frozen
    assert not np.array_equal(v0, v1)  # while the critic learns
    assert not np.array_equal(a1, a2)  # update 2: trainable
    assert logs and "128 steps" in logs[0]
    assert all(q.requires_grad for q in imitation.actor_parameters(model.policy))


def _tiny_pretrained_run(cfg, tmp_path, cycle_csv, critic_steps: int, **section):
    """Train ``cfg`` with a pretrain section shrunk to seconds (two 120 s windows of
    ``cycle_csv``, one DAgger round) into ``tmp_path / "run"``; (report, log lines)."""
    cfg.section.update(n_envs=2, eval_freq=0, checkpoint_freq=0,
                       policy_kwargs={"net_arch": [16, 16]},
                       pretrain={"window_s": 120, "stride_s": 150, "rounds": 1,
                                 "first_steps": 40, "round_steps": 30, "n_envs": 4,
                                 "critic_steps": critic_steps}, **section)
    cfg.section["env_kwargs"] = {**cfg.section["env_kwargs"], "cycles": [str(cycle_csv)],
                                 "min_segment_s": 100}
    cfg.section["eval_env_kwargs"] = {"cycles": [str(cycle_csv)]}
    logs = []
    report = tr.train(cfg, tmp_path / "run", progress=False, log=logs.append)
    return report, logs


def test_train_with_pretrain_smoke(tmp_path, wltc_head_csv):
    from evgym.agents import harness

    cfg = tr.resolve_config(preset="volt-ppo-route")  # the bundled default's recipe
    assert cfg.env_kwargs["route_preview_s"] == [60, 300]
    report, logs = _tiny_pretrained_run(cfg, tmp_path, wltc_head_csv, 256, n_timesteps=512,
                                        n_steps=128, batch_size=128, n_epochs=2)
    pre = report["pretrain"]
    assert pre["windows"] == 2 and [r["round"] for r in pre["rounds"]] == [0, 1]
    labels = [r["labels"] for r in pre["rounds"]]
    # round 0: 40 steps x 4 envs minus the unlabelled last 60 s of each 120 s window
    assert 0 < labels[0] <= 160 and labels[1] > labels[0]
    assert report["soc_costate_g_per_soc"] > 0
    assert report["total_wall_s"] >= report["wall_s"] + pre["wall_s"]
    text = (tmp_path / "run" / "report.md").read_text()
    assert "DAgger imitation of the DP (2 windows of 120 s" in text
    assert any("actor trainable from 256 steps" in m for m in logs)
    # the harness drives it in its training action mode, standardisation included
    row, _ = harness.run_episode("volt", f"ppo:{tmp_path / 'run'}", str(wltc_head_csv))
    assert row["action_mode"] == "control" and row["completed"]
    from stable_baselines3 import PPO

    ext = PPO.load(tmp_path / "run" / "model.zip", device="cpu").policy.features_extractor
    assert isinstance(ext, imitation.Standardize)
    assert not np.allclose(ext.std.numpy(), 1.0)  # the imitation's input statistics


def test_soc_costate_reward_needs_one_ambient():
    with pytest.raises(ConfigError, match="one ambient temperature.*ambient_c must be a number"):
        make_sb3_vec_env(VOLT, 1, {"action_mode": "control", "ambient_c": [0.0, 30.0]},
                            reward="soc-costate")
    with pytest.raises(ConfigError, match="are for the Volt PHEV env"):
        make_sb3_vec_env("evgym/Bolt2Speed-v0", 1, {}, reward="soc-costate")


def test_box_actions_of_the_dp_controls_map_back_to_them():
    from evgym.agents.dp import VoltControlSet
    from evgym.envs.volt_env import build_volt_core

    ctrl = VoltControlSet.build(load_vehicle("volt"), 11)
    idx = np.arange(ctrl.size)
    box = imitation.control_box_actions(ctrl, idx)
    assert box.shape == (ctrl.size, 2) and np.all(np.abs(box) <= 1.0)
    np.testing.assert_array_equal(imitation.box_control_index(ctrl, box), idx)
    # the fitted targets (within +-0.96) still map back to the same controls
    lim = imitation.BOX_TARGET_LIMIT
    np.testing.assert_array_equal(imitation.box_control_index(ctrl, np.clip(box, -lim, lim)),
                                  idx)
    # and the env reads each box action as that control's mode and engine power
    core = build_volt_core(ctrl.size, action_mode="continuous")
    core.reset_envs(np.arange(ctrl.size))
    controls, info = core.controls_from_actions(box.astype(np.float32), core.state,
                                                core.demand_at())
    np.testing.assert_array_equal(controls.mode, ctrl.mode)
    np.testing.assert_allclose(controls.engine_power_w, ctrl.power_w, rtol=1e-6, atol=1e-2)


def test_train_sac_with_pretrain_smoke(tmp_path, wltc_head_csv):
    from stable_baselines3 import SAC

    from evgym.agents import harness

    cfg = tr.resolve_config(preset="volt-sac")
    report, logs = _tiny_pretrained_run(cfg, tmp_path, wltc_head_csv, 200, n_timesteps=300,
                                        learning_starts=20, batch_size=32, buffer_size=1000,
                                        final_model="last")
    pre = report["pretrain"]
    assert pre["windows"] == 2 and [r["round"] for r in pre["rounds"]] == [0, 1]
    assert all(0.0 <= r["accuracy"] <= 1.0 for r in pre["rounds"])
    assert any("actor trainable from" in m for m in logs)
    model = SAC.load(tmp_path / "run" / "model.zip", device="cpu")
    for part in (model.policy.actor, model.policy.critic, model.policy.critic_target):
        ext = part.features_extractor
        assert isinstance(ext, imitation.Standardize)
        assert not np.allclose(ext.std.numpy(), 1.0)
    row, _ = harness.run_episode("volt", f"sac:{tmp_path / 'run'}", str(wltc_head_csv))
    assert row["action_mode"] == "continuous" and row["completed"]
