evgym/VoltPHEV-v0:
  ppo:
    policy: MlpPolicy
    n_timesteps: 3600000
    n_envs: 16
    normalize:
      norm_obs: true
      norm_reward: true
    env_kwargs:
      action_mode: mode
      cycles:
      - wltc3b
      random_segment: true
      min_segment_s: 300
      init_soc:
      - 0.16
      - 0.19
      cold_start: false
      ambient_c: 22.0
    eval_env_kwargs:
      init_soc: 0.17
    eval_freq: 400000
    checkpoint_freq: 1200000
    max_minutes: 27
    policy_kwargs:
      net_arch:
      - 64
      - 64
      activation_fn: tanh
    reward: soc-dense
    bootstrap_on_terminate: true
    terminal_penalty: 2000
    pretrain: null
    learning_rate: 0.0003
    n_steps: 256
    batch_size: 512
    n_epochs: 10
    gamma: 0.95
    gae_lambda: 0.95
    ent_coef: 0.01
