"""SB3 training: the VecEnv adapter's autoreset semantics, config validation, and a
training smoke test that saves, reloads (``make_agent("ppo:PATH", env)``) and acts."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402

import evgym  # noqa: E402, F401
from evgym.agents import train as tr  # noqa: E402
from evgym.agents.protocol import make_agent  # noqa: E402
from evgym.agents.training import config as tc  # noqa: E402
from evgym.agents.training import envs as te  # noqa: E402
from evgym.agents.training import report as trep  # noqa: E402
from evgym.agents.training import run_folder  # noqa: E402
from evgym.config import ConfigError  # noqa: E402
from evgym.sb3_vec import SB3VecEnv  # noqa: E402

BOLT2 = "evgym/Bolt2Speed-v0"
VOLT = "evgym/VoltPHEV-v0"


def _short(**extra):
    # 3..6 s random segments of WLTC: episodes end at different steps per env
    return dict(cycles=["wltc3b"], random_segment=True, min_segment_s=3, max_segment_s=6,
                **extra)


@pytest.fixture(scope="module")
def short_cycle_csv(tmp_path_factory):
    """A 40 s speed trace (accelerate, cruise, brake) for quick evaluation episodes."""
    path = tmp_path_factory.mktemp("cycles") / "mini.csv"
    t = np.arange(41)
    v = np.interp(t, [0, 10, 30, 40], [0.0, 12.0, 12.0, 0.0])
    rows = "\n".join(f"{ti},{vi:.4f},0,0" for ti, vi in zip(t, v, strict=True))
    path.write_text("cycSecs,cycMps,cycGrade,cycRoadType\n" + rows + "\n")
    return path


# --------------------------------------------------------------------------- adapter


@pytest.mark.parametrize("n", [1, 3])
def test_adapter_resets_in_the_step_that_ends_the_episode(n):
    """N adapter envs equal N single envs (seeds s + i) that are reset, without a seed,
    in the step that ends their episode: rewards, dones, observations step by step;
    the done step returns the next episode's first observation and the real last one
    as ``terminal_observation``; no zero-reward autoreset transition appears."""
    kwargs = dict(action_mode="gear", **_short())
    adapter = te.make_sb3_vec_env(BOLT2, n, kwargs)
    singles = [gym.make(BOLT2, **kwargs) for _ in range(n)]
    adapter.seed(7)
    obs = adapter.reset()
    for i, env in enumerate(singles):
        s_obs, _ = env.reset(seed=7 + i)
        np.testing.assert_array_equal(obs[i], s_obs)
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(30):
        actions = rng.integers(0, 2, size=n)
        obs, reward, done, infos = adapter.step(actions)
        assert obs.dtype == np.float32 and reward.dtype == np.float32
        for i, env in enumerate(singles):
            s_obs, s_rew, s_term, s_trunc, _ = env.step(int(actions[i]))
            assert reward[i] == pytest.approx(s_rew, rel=1e-6)
            assert done[i] == (s_term or s_trunc)
            if done[i]:
                episodes += 1
                np.testing.assert_array_equal(infos[i]["terminal_observation"], s_obs)
                assert infos[i]["TimeLimit.truncated"] == bool(s_trunc and not s_term)
                s_obs, _ = env.reset()  # no seed: the env's own generator, as autoreset
            else:
                assert "terminal_observation" not in infos[i]
            np.testing.assert_array_equal(obs[i], s_obs)
    assert episodes >= 3 * n


def test_native_env_is_next_step():
    """What the adapter corrects: the native env's step after an episode end is an
    autoreset step with reward 0 that ignores its action."""
    native = gym.make_vec(BOLT2, num_envs=1, vectorization_mode="vector_entry_point",
                          action_mode="gear", **_short())
    assert native.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    native.reset(seed=0)
    for _ in range(10):
        _, _, term, trunc, _ = native.step(np.array([0]))
        if term[0] or trunc[0]:
            break
    _, reward, term, trunc, _ = native.step(np.array([1]))
    assert reward[0] == 0.0 and not term[0] and not trunc[0]


def test_adapter_same_step_env_and_pinned_options():
    envs = gym.vector.SyncVectorEnv(
        [lambda: gym.make(BOLT2, action_mode="gear", **_short()) for _ in range(2)],
        autoreset_mode=AutoresetMode.SAME_STEP)
    adapter = SB3VecEnv(envs)
    adapter.seed(0)
    adapter.reset()
    seen = 0
    for _ in range(15):
        obs, _, done, infos = adapter.step(np.array([0, 1]))
        for i in np.flatnonzero(done):
            seen += 1
            assert infos[i]["terminal_observation"].shape == obs[i].shape
    assert seen >= 2
    pinned = te.make_sb3_vec_env(BOLT2, 3, dict(action_mode="gear",
                                                cycles=["udds", "hwfet", "us06"]),
                                 info_keys=("cycle",),
                                 per_env_options=[{"cycle": i} for i in range(3)])
    pinned.reset()
    assert [info["cycle"] for info in pinned.reset_infos] == ["udds", "hwfet", "us06"]
    with pytest.raises(ValueError, match="per_env_options"):
        SB3VecEnv(envs, per_env_options=[{}, {}])


# --------------------------------------------------------------------------- config


def _write(tmp_path, text: str):
    path = tmp_path / "agents.yaml"
    path.write_text(text)
    return path


def test_config_unknown_key_has_hint(tmp_path):
    path = _write(tmp_path, "evgym/VoltPHEV-v0:\n  ppo:\n    n_timestep: 100\n")
    with pytest.raises(ConfigError, match=r"agents\.yaml.*n_timestep.*did you mean "
                                          r"'n_timesteps'"):
        tr.load_config(path)


@pytest.mark.parametrize("text, pattern", [
    ("evgym/VoltPHEV-v1:\n  ppo: {}\n", r"VoltPHEV-v1.*did you mean 'evgym/VoltPHEV-v0'"),
    ("evgym/VoltPHEV-v0:\n  ppo2: {}\n",
     r"unknown key 'evgym/VoltPHEV-v0\.ppo2' for the algorithms.*did you mean 'ppo'"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    env_kwargs: {action_mod: mode}\n",
     r"env_kwargs.*action_mod.*did you mean 'action_mode'"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    normalize: {norm_ob: true}\n",
     r"normalize.*norm_ob.*did you mean 'norm_obs'"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    n_steps: 64\n    reward: soc_dense\n",
     r"key 'evgym/VoltPHEV-v0\.ppo\.reward' must be one of env, soc-dense, soc-costate, "
     r"got 'soc_dense'; did you mean 'soc-dense'"),
    ("presets:\n  p:\n    env: evgym/Bolt2Speed-v0\n    algo: sac\n    lerning_rate: 1\n",
     r"presets\.p.*lerning_rate.*did you mean 'learning_rate'"),
    ("presets:\n  p:\n    algo: sac\n", r"missing required key 'presets\.p\.env'"),
    ("presets:\n  p:\n    env: evgym/Bolt2Speed-v0\n    algo: sac\n    final_model: top\n",
     r"presets\.p\.final_model' must be one of last, best, got 'top'"),
    # SB3 hyperparameters of the wrong type or range: named, before any training
    ("evgym/VoltPHEV-v0:\n  ppo:\n    n_steps: sixty-four\n",
     r"ppo\.n_steps' must be an integer >= 1, got 'sixty-four'"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    n_timesteps: .inf\n",
     r"ppo\.n_timesteps' must be an integer >= 1, got inf"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    n_steps: .nan\n", r"ppo\.n_steps' must be an integer"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    gamma: high\n",
     r"ppo\.gamma' must be a number in \[0, 1\], got 'high'"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    gae_lambda: 1.5\n", r"gae_lambda' must be a number in"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    ent_coef: auto\n",
     r"ppo\.ent_coef' must be a number >= 0, got 'auto'"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    clip_range: -0.2\n",
     r"clip_range' must be a positive number or 'lin_<number>'"),
    ("evgym/Bolt2Speed-v0:\n  sac:\n    ent_coef: automatic\n",
     r"sac\.ent_coef' must be a number >= 0, or 'auto'"),
    ("evgym/Bolt2Speed-v0:\n  sac:\n    train_freq: [4, steps]\n",
     r"train_freq' must be an integer >= 1 or \[n, 'step' \| 'episode'\]"),
    ("evgym/Bolt2Speed-v0:\n  sac:\n    replay_buffer_class: HerReplayBuffer\n",
     r"replay_buffer_class' must be a Python class; it cannot be set from a config file"),
])
def test_config_errors(tmp_path, text, pattern):
    with pytest.raises(ConfigError, match=pattern):
        tr.load_config(_write(tmp_path, text))


@pytest.mark.parametrize("text, message", [
    ("evgym/VoltPHEV-v0:\n  ppo:\n    normalize: 5\n",
     "key 'evgym/VoltPHEV-v0.ppo.normalize' must be true or false, or a mapping of "
     "NormalizeOptions fields, or null, got 5"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    policy_kwargs: {net_arch: [8], activation_fn: rellu}\n",
     "key 'evgym/VoltPHEV-v0.ppo.policy_kwargs.activation_fn' must be one of tanh, relu, elu, "
     "leaky_relu, gelu, silu, got 'rellu'; did you mean 'relu'?"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    pretrain: 3\n",
     "key 'evgym/VoltPHEV-v0.ppo.pretrain' must be true or false, or a mapping, or null, got 3"),
    ("evgym/VoltPHEV-v0:\n  ppo:\n    max_minutes: 0\n",
     "key 'evgym/VoltPHEV-v0.ppo.max_minutes' must be a number > 0 or null, got 0"),
    ("presets:\n  p:\n    env: VoltPHEV-v9\n    algo: ppo\n",
     "key 'presets.p.env': unknown env id 'VoltPHEV-v9'; did you mean 'evgym/VoltPHEV-v0'?"),
    ("presets:\n  p:\n    env: VoltPHEV-v0\n    algo: ppo2\n",
     "key 'presets.p.algo' must be one of ppo, sac, dqn, got 'ppo2'; did you mean 'ppo'?"),
    ("presets:\n  p:\n    env: VoltPHEV-v0\n    algo: ppo\n    seed: -1\n",
     "key 'presets.p.seed' must be an integer >= 0, got -1"),
])
def test_config_errors_name_the_file_and_the_dotted_key(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        tr.load_config(path)
    assert str(exc.value).startswith(f"{path}: {message}")


def test_counts_written_as_floats_are_read_as_integers(tmp_path):
    text = ("evgym/VoltPHEV-v0:\n  ppo:\n    n_timesteps: 3.0e+5\n    eval_freq: 0\n"
            "presets:\n  p:\n    env: VoltPHEV-v0\n    algo: ppo\n    seed: 2.0\n"
            "    n_envs: 4.0\n")
    source = text
    cfg = tr.load_config(_write(tmp_path, text))
    section = cfg["sections"][(VOLT, "ppo")]
    assert section == {"n_timesteps": 300000, "eval_freq": 0}
    assert type(section["n_timesteps"]) is int
    preset = cfg["presets"]["p"]
    assert preset["seed"] == 2 and type(preset["seed"]) is int
    assert preset["overrides"] == {"n_envs": 4} and type(preset["overrides"]["n_envs"]) is int
    assert text == source


def test_moved_names_still_import_from_train_with_a_warning():
    from evgym.agents.training import rewards
    from evgym.sb3_vec import SB3VecEnv as Home

    with pytest.warns(DeprecationWarning, match="evgym.sb3_vec.SB3VecEnv"):
        assert tr.SB3VecEnv is Home
    with pytest.warns(DeprecationWarning, match="training.rewards.SocDenseReward"):
        assert tr.SocDenseReward is rewards.SocDenseReward
    with pytest.raises(AttributeError, match="no_such_name"):
        tr.no_such_name  # noqa: B018


def test_valid_hyperparameter_forms_pass(tmp_path):
    text = ("evgym/Bolt2Speed-v0:\n  sac:\n    ent_coef: auto_0.1\n    target_entropy: auto\n"
            "    train_freq: [1, episode]\n    gradient_steps: -1\n"
            "  ppo:\n    clip_range: lin_0.2\n    target_kl: null\n    gamma: 1\n")
    cfg = tr.load_config(_write(tmp_path, text))
    assert cfg["sections"][("evgym/Bolt2Speed-v0", "sac")]["ent_coef"] == "auto_0.1"


def test_command_in_the_report_reproduces_the_options(tmp_path):
    path = _write(tmp_path, "evgym/Bolt2Speed-v0:\n  ppo:\n    n_steps: 64\n")
    cfg = tr.resolve_config("evgym/Bolt2Speed-v0", "ppo", config=path, steps=512, seed=3,
                            num_envs=2, max_minutes=1.5)
    assert trep.command_line(cfg) == (f"evgym train --env evgym/Bolt2Speed-v0 --algo ppo --seed 3 "
                                f"--config {path} --steps 512 --num-envs 2 --max-minutes 1.5")
    assert trep.command_line(tr.resolve_config(preset="bolt2-ppo")) == (
        "evgym train --preset bolt2-ppo --seed 0")


def test_planned_timesteps_counts_whole_rollouts():
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("CartPole-v1", n_envs=2)
    ppo = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu")
    assert tr.planned_timesteps(ppo, 256) == 256 and tr.planned_timesteps(ppo, 257) == 384
    dqn = DQN("MlpPolicy", venv, train_freq=4, learning_starts=0, device="cpu")
    assert tr.planned_timesteps(dqn, 10) == 16
    dqn.learn(10)
    assert dqn.num_timesteps == 16  # what SB3 actually runs


def test_overwrite_clears_only_the_earlier_runs_files(tmp_path):
    out = tmp_path / "run"
    (out / "checkpoints").mkdir(parents=True)
    (out / "checkpoints" / "ppo_100_steps.zip").write_text("x")
    for name in ("model.zip", "vecnormalize.pkl", "best_model.zip", "report.json",
                 "notes.txt"):
        (out / name).write_text("x")
    removed = run_folder.clear_run_folder(out)
    assert set(removed) == {"model.zip", "vecnormalize.pkl", "best_model.zip", "report.json",
                            "checkpoints/"}
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # the user's file stays


def test_a_refused_start_writes_no_output_folder(tmp_path):
    cfg = tr.resolve_config("evgym/BoltBEV-v0", "dqn")
    out = tmp_path / "never"
    with pytest.raises(ConfigError, match="DQN needs a Discrete"):
        tr.train(cfg, out, progress=False, log=lambda m: None)
    assert not out.exists()


def test_bundled_config_and_presets():
    cfg = tr.load_config()
    assert {"volt-ppo-route", "volt-ppo-dp", "volt-ppo-mode", "bolt2-ppo"} <= set(
        cfg["presets"])
    volt = tr.resolve_config(preset="volt-ppo-mode")
    assert volt.env_id == VOLT and volt.algo == "ppo"
    assert volt.env_kwargs["action_mode"] == "mode" and volt.env_kwargs["cold_start"] is False
    assert volt.eval_env_kwargs["cycles"] == list(tc.DEFAULT_EVAL_CYCLES)
    assert not set(volt.env_kwargs["cycles"]) & set(volt.eval_env_kwargs["cycles"])
    bolt = tr.resolve_config(preset="bolt2-ppo", steps=123, seed=4)
    assert bolt.env_kwargs["action_mode"] == "gear+regen"
    assert bolt.get("n_timesteps") == 123 and bolt.seed == 4
    with pytest.raises(ConfigError, match="did you mean 'bolt2-ppo'"):
        tr.resolve_config(preset="bolt2-pp")
    with pytest.raises(ConfigError, match="disagrees"):
        tr.resolve_config(algo="sac", preset="bolt2-ppo")


def test_algorithm_must_fit_the_action_space():
    cfg = tr.resolve_config(VOLT, "sac")
    cfg.section["env_kwargs"] = {"action_mode": "mode"}
    with pytest.raises(ConfigError, match="SAC needs a continuous.*action_mode 'mode'.*"
                       "set env_kwargs.action_mode to 'continuous'"):
        te.build_envs(cfg)
    cfg = tr.resolve_config(VOLT, "dqn")
    cfg.section["env_kwargs"] = {"action_mode": "mode+power"}
    with pytest.raises(ConfigError, match="DQN needs a Discrete.*action_mode 'mode\\+power'.*"
                       "set env_kwargs.action_mode to 'mode' or 'control'"):
        te.build_envs(cfg)
    cfg = tr.resolve_config("evgym/BoltBEV-v0", "dqn")
    with pytest.raises(ConfigError, match="DQN needs a Discrete.*the env's default.*"
                       "BoltBEV-v0 has no such action mode; use --algo ppo or sac"):
        te.build_envs(cfg)


def test_cli_reports_config_errors(tmp_path, capsys):
    from evgym.cli import main

    path = _write(tmp_path, "evgym/Bolt2Speed-v0:\n  ppo:\n    bach_size: 64\n")
    code = main(["train", "--env", "evgym/Bolt2Speed-v0", "--algo", "ppo", "--config",
                 str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "evgym: error:" in err and "did you mean 'batch_size'" in err


# --------------------------------------------------------------------------- training


def _tiny(cfg: tr.TrainConfig, eval_csv, **env_kwargs) -> tr.TrainConfig:
    cfg.section.update(n_timesteps=256, n_envs=2, n_steps=64, batch_size=64, n_epochs=2,
                       eval_freq=128, checkpoint_freq=256,
                       policy_kwargs={"net_arch": [16, 16]})
    cfg.section["env_kwargs"] = {**cfg.section.get("env_kwargs", {}), "random_segment": True,
                                 "min_segment_s": 20, "max_segment_s": 40, **env_kwargs}
    cfg.section["eval_env_kwargs"] = {"cycles": [str(eval_csv)]}
    return cfg


def test_train_volt_ppo_save_load_act(tmp_path, short_cycle_csv, monkeypatch):
    cfg = _tiny(tr.resolve_config(preset="volt-ppo-mode"), short_cycle_csv)
    out = tmp_path / "volt"
    report = tr.train(cfg, out, progress=False, log=lambda m: None)
    for name in ("model.zip", "best_model.zip", "vecnormalize.pkl", "config.yaml",
                 "report.json", "report.md"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("*.zip"))
    assert report["timesteps"] >= 256
    assert report["training"]["cycles"] == ["wltc3b"]
    assert report["evaluation"]["cycles"] == [str(short_cycle_csv)]
    assert report["evaluation"]["held_out"] is True
    row = report["final_evaluation"]["mini"]
    assert row["steps"] == 40 and np.isfinite(row["soc_corrected_fuel_g"])
    assert "wltc3b" in (out / "report.md").read_text()
    # the resolved config is valid input again
    assert tr.load_config(out / "config.yaml")["sections"]
    # a second run into the same folder would replace this one's files: refused
    before = (out / "model.zip").read_bytes()
    with pytest.raises(ConfigError, match="already holds a training run.*--overwrite"):
        tr.train(cfg, out, progress=False, log=lambda m: None)
    assert (out / "model.zip").read_bytes() == before

    env = gym.make(VOLT, action_mode="mode", cycles=[str(short_cycle_csv)])
    agent = make_agent(f"ppo:{out}", env)
    agent.reset(seed=0)
    obs, info = env.reset(seed=0)
    for _ in range(10):
        action = agent.act(obs, info)
        assert env.action_space.contains(np.asarray(action, dtype=np.int64))
        obs, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
    # a model for another action mode: clear error naming the training action mode
    other = gym.make(VOLT, action_mode="continuous", cycles=[str(short_cycle_csv)])
    with pytest.raises(ValueError, match="action_mode='mode'"):
        make_agent(f"ppo:{out / 'model.zip'}", other)
    # no path: the bundled pretrained policy of the preset, or a how-to-train error
    from evgym.agents import sb3_agents

    monkeypatch.setattr(sb3_agents, "PRETRAINED_DIR", tmp_path / "pretrained")
    with pytest.raises(ValueError, match="evgym train --preset volt-ppo-route"):
        make_agent("ppo", env)
    (tmp_path / "pretrained" / "volt-ppo-route").mkdir(parents=True)
    (tmp_path / "pretrained" / "volt-ppo-route" / "model.zip").write_bytes(
        (out / "model.zip").read_bytes())
    assert make_agent("ppo", env).model_path.parent.name == "volt-ppo-route"
    with pytest.raises(ValueError, match="model file not found"):
        make_agent(f"ppo:{tmp_path / 'missing.zip'}", env)


def test_train_bolt2_ppo_gear_regen_load_act(tmp_path, short_cycle_csv):
    """Trained with a route preview: the harness makes the policy's env with it."""
    from evgym.agents.harness import run_episode
    from evgym.agents.sb3_agents import policy_env_kwargs

    cfg = _tiny(tr.resolve_config(preset="bolt2-ppo"), short_cycle_csv, route_preview_s=[10.0])
    cfg.section["checkpoint_freq"] = 0
    out = tmp_path / "bolt2"
    report = tr.train(cfg, out, progress=False, log=lambda m: None)
    row = report["final_evaluation"]["mini"]
    assert row["wh_per_km"] is not None and np.isfinite(row["battery_kwh"])
    assert report["action_mode"] == "gear+regen"
    env = gym.make(BOLT2, action_mode="gear+regen", cycles=[str(short_cycle_csv)],
                   route_preview_s=[10.0])
    agent = make_agent(f"ppo:{out / 'model.zip'}", env)
    obs, info = env.reset(seed=1)
    for _ in range(5):
        action = agent.act(obs, info)
        assert env.action_space.contains(action)
        obs, *_rest, info = env.step(action)
    assert policy_env_kwargs(f"ppo:{out}", BOLT2) == {"action_mode": "gear+regen",
                                                       "route_preview_s": [10.0]}
    summary, _ = run_episode("bolt2", f"ppo:{out}", str(short_cycle_csv))
    assert summary["completed"] and np.isfinite(summary["battery_kwh"])
    # without the preview, or with another horizon (same shape): refused, with the fix
    fix = r"make the env with route_preview_s=\[10.0\]"
    with pytest.raises(ValueError, match=r"route_preview_s=\(\); " + fix):
        make_agent(f"ppo:{out}", gym.make(BOLT2, action_mode="gear+regen"))
    with pytest.raises(ValueError, match=r"route_preview_s=\(20.0,\); " + fix):
        make_agent(f"ppo:{out}", gym.make(BOLT2, action_mode="gear+regen",
                                          route_preview_s=[20.0]))


def test_policy_env_kwargs_carry_what_the_action_means():
    """The mode action's engine power floor changes what an action does, so a
    policy's env is made with the floor it was trained with (other kwargs not)."""
    from evgym.agents.sb3_agents import _space_kwargs

    report = {"training": {"env_kwargs": {"mode_engine_min_power_w": 20000.0,
                                          "cycles": ["wltc3b"], "random_segment": True}}}
    assert _space_kwargs(report) == {"mode_engine_min_power_w": 20000.0}
    assert _space_kwargs({"training": {"env_kwargs": {"cycles": ["wltc3b"]}}}) == {}


@pytest.mark.parametrize("bootstrap", [False, True])
def test_adapter_termination_flags_and_penalty(bootstrap):
    """A battery-empty end: done, ``terminated`` in the info, bootstrapped as a time
    limit only when asked, and the terminal penalty subtracted on that step only."""
    kwargs = dict(action_mode="gear", cycles=["us06"], init_soc=0.0502)
    plain = te.make_sb3_vec_env(BOLT2, 1, kwargs)
    shaped = te.make_sb3_vec_env(BOLT2, 1, kwargs, bootstrap_on_terminate=bootstrap,
                                 terminal_penalty=50.0)
    for env in (plain, shaped):
        env.seed(0)
        env.reset()
    for _ in range(600):
        _, r0, d0, i0 = plain.step(np.array([0]))
        _, r1, d1, i1 = shaped.step(np.array([0]))
        assert d0[0] == d1[0]
        if d0[0]:
            break
        assert r1[0] == r0[0]
    assert d1[0] and i1[0]["terminated"] is True
    assert i0[0]["TimeLimit.truncated"] is False
    assert i1[0]["TimeLimit.truncated"] is bootstrap
    assert r1[0] == pytest.approx(r0[0] - 50.0)


@pytest.mark.parametrize("algo, mode", [("sac", "gear+regen"), ("dqn", "gear")])
def test_train_bolt2_off_policy_smoke(tmp_path, short_cycle_csv, algo, mode):
    cfg = tr.resolve_config(BOLT2, algo)
    cfg.section.update(n_timesteps=200, n_envs=2, learning_starts=50, buffer_size=1000,
                       batch_size=32, eval_freq=0, checkpoint_freq=0,
                       policy_kwargs={"net_arch": [16, 16]})
    cfg.section["env_kwargs"] = {**cfg.section["env_kwargs"], "min_segment_s": 20,
                                 "max_segment_s": 40}
    cfg.section["eval_env_kwargs"] = {"cycles": [str(short_cycle_csv)]}
    out = tmp_path / algo
    report = tr.train(cfg, out, progress=False, log=lambda m: None)
    assert report["action_mode"] == mode and report["timesteps"] >= 200
    env = gym.make(BOLT2, action_mode=mode, cycles=[str(short_cycle_csv)])
    agent = make_agent(f"{algo}:{out}", env)
    obs, info = env.reset(seed=0)
    assert env.action_space.contains(np.asarray(agent.act(obs, info)).astype(
        env.action_space.dtype))


def test_cli_summary_flags_a_battery_that_emptied(monkeypatch, capsys):
    from evgym.cli import main

    report = {"final_evaluation": {
        "udds": {"fuel_g": 24.2, "soc_corrected_fuel_g": 128.1, "final_soc": 0.15,
                 "terminated": True, "steps": 228},
        "hwfet": {"fuel_g": 500.0, "soc_corrected_fuel_g": 505.0, "final_soc": 0.17,
                  "terminated": False, "steps": 765}}}
    monkeypatch.setattr(tr, "train", lambda *a, **k: report)
    assert main(["train", "--preset", "volt-ppo-mode", "--out", "somewhere"]) == 0
    out = capsys.readouterr().out.splitlines()
    udds = next(line for line in out if "udds" in line)
    hwfet = next(line for line in out if "hwfet" in line)
    assert "BATTERY EMPTY at step 228" in udds and "EMPTY" not in hwfet


def test_cli_json_stdout_is_only_the_report(monkeypatch, capsys):
    """What training prints (SB3's progress bar and log write to stdout) goes to
    stderr, so ``evgym train --json`` stdout parses as the report."""
    import json

    from evgym.cli import main

    report = {"final_evaluation": {}, "timesteps": 64}

    def noisy_train(*a, **k):
        print("  12%|#         | 8/64 [00:01<00:07]")  # what a progress bar draws
        return report

    monkeypatch.setattr(tr, "train", noisy_train)
    assert main(["train", "--preset", "volt-ppo-mode", "--out", "somewhere", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == report
    assert "8/64" in captured.err


def test_final_model_best_makes_the_best_evaluation_model_zip(tmp_path, short_cycle_csv):
    cfg = tr.resolve_config(BOLT2, "sac")
    cfg.section.update(n_timesteps=240, n_envs=2, learning_starts=20, buffer_size=1000,
                       batch_size=32, eval_freq=60, checkpoint_freq=0, final_model="best",
                       policy_kwargs={"net_arch": [16, 16]})
    cfg.section["env_kwargs"] = {**cfg.section["env_kwargs"], "min_segment_s": 20,
                                 "max_segment_s": 40}
    # a fixed initial SOC, so that every evaluation starts alike
    cfg.section["eval_env_kwargs"] = {"cycles": [str(short_cycle_csv)], "init_soc": 0.9}
    out = tmp_path / "best"
    report = tr.train(cfg, out, progress=False, log=lambda m: None)
    hist = report["evaluations"]
    assert len(hist) == 4
    rewards = [h["mean_reward"] for h in hist]
    assert report["final_model_timesteps"] == hist[rewards.index(max(rewards))]["timesteps"]
    assert (out / "model.zip").read_bytes() == (out / "best_model.zip").read_bytes()
    assert report["files"]["last_model"] == "last_model.zip"
    assert "the best model on the evaluation cycles" in (out / "report.md").read_text()
    # the final evaluation is the best model's: its reward is the best one's
    (final,) = report["final_evaluation"].values()
    assert final["reward"] == pytest.approx(max(rewards))


@pytest.mark.parametrize("update, message", [
    ({"eval_freq": 0}, "final_model 'best' needs evaluations during training"),
    ({"normalize": True}, "final_model 'best' cannot be used with normalize.norm_obs"),
])
def test_final_model_best_needs_evaluations_and_no_obs_statistics(tmp_path, update, message):
    cfg = tr.resolve_config(BOLT2, "sac")
    cfg.section.update(final_model="best", **update)
    with pytest.raises(ConfigError, match=message):
        tr.train(cfg, tmp_path / "x", progress=False, log=lambda m: None)
    assert not (tmp_path / "x").exists()



def test_an_evaluation_that_emptied_the_battery_is_never_the_best():
    from evgym.agents.training.callbacks import is_new_best

    whole = {"wltc3b": {"reward": -3404.6, "terminated": False}}
    cut = {"wltc3b": {"reward": -2446.0, "terminated": True}}  # fewer steps to pay for
    assert is_new_best(whole, -3404.6, -np.inf)
    assert not is_new_best(cut, -2446.0, -3404.6)  # a higher reward, but cut short
    assert not is_new_best(whole, -3404.6, -3404.6)  # the first of equals stays
    assert is_new_best({"a": {"terminated": False}, "b": {"terminated": False}}, -1.0, -2.0)
    assert not is_new_best({"a": {"terminated": False}, "b": {"terminated": True}}, -1.0, -2.0)
