evgym/VoltPHEV-v0:
  ppo:
    policy: MlpPolicy
    n_timesteps: 2200000
    n_envs: 16
    normalize:
      norm_obs: false
      norm_reward: true
    env_kwargs:
      action_mode: control
      cycles:
      - wltc3b
      random_segment: true
      min_segment_s: 300
      init_soc:
      - 0.16
      - 0.19
      cold_start: false
      ambient_c: 22.0
      route_preview_s:
      - 60
      - 300
    eval_env_kwargs:
      init_soc: 0.17
    eval_freq: 400000
    checkpoint_freq: 1100000
    max_minutes: 22
    policy_kwargs:
      net_arch:
      - 128
      - 128
      activation_fn: tanh
    reward: soc-costate
    bootstrap_on_terminate: true
    terminal_penalty: 2000
    pretrain:
      window_s: 600
      stride_s: 150
      rounds: 8
      temperature_g: 0.2
      critic_steps: 200000
    learning_rate: 2.0e-05
    n_steps: 256
    batch_size: 512
    n_epochs: 10
    gamma: 0.95
    gae_lambda: 0.95
    ent_coef: 0.0
    clip_range: 0.1
