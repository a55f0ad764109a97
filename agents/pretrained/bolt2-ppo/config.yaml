evgym/Bolt2Speed-v0:
  ppo:
    policy: MlpPolicy
    n_timesteps: 6000000
    n_envs: 64
    normalize:
      norm_obs: false
      norm_reward: true
    env_kwargs:
      action_mode: gear+regen
      cycles:
      - wltc3b
      random_segment: true
      min_segment_s: 300
      init_soc:
      - 0.3
      - 0.95
    eval_env_kwargs:
      init_soc: 0.9
    eval_freq: 250000
    checkpoint_freq: 1000000
    max_minutes: 27
    policy_kwargs:
      net_arch:
      - 64
      - 64
      activation_fn: tanh
    reward: env
    bootstrap_on_terminate: false
    terminal_penalty: 0.0
    pretrain: null
    learning_rate: 0.0003
    n_steps: 128
    batch_size: 2048
    n_epochs: 10
    gamma: 0.9
    gae_lambda: 0.8
    ent_coef: 0.0
