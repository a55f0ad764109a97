evgym/VoltPHEV-v0:
  sac:
    policy: MlpPolicy
    n_timesteps: 400000
    n_envs: 16
    normalize:
      norm_obs: false
      norm_reward: true
    env_kwargs:
      action_mode: continuous
      cycles:
      - wltc3b
      random_segment: true
      init_soc:
      - 0.16
      - 0.19
      min_segment_s: 300
      cold_start: false
      ambient_c: 22.0
      route_preview_s:
      - 60
      - 300
    eval_env_kwargs:
      init_soc: 0.17
      cycles:
      - wltc3b
    eval_freq: 50000
    checkpoint_freq: 200000
    max_minutes: 27
    policy_kwargs:
      net_arch:
      - 128
      - 128
    reward: soc-costate
    bootstrap_on_terminate: true
    terminal_penalty: 2000
    pretrain:
      window_s: 600
      stride_s: 150
      rounds: 8
      temperature_g: 0.2
      critic_steps: 150000
    final_model: best
    learning_rate: 3.0e-05
    buffer_size: 400000
    learning_starts: 2000
    batch_size: 256
    gamma: 0.99
    train_freq: 1
    gradient_steps: 4
    ent_coef: auto_0.01
