evgym/Bolt2Speed-v0:
  sac:
    policy: MlpPolicy
    n_timesteps: 400000
    n_envs: 16
    normalize:
      norm_obs: false
      norm_reward: true
    env_kwargs:
      action_mode: gear+regen
      cycles:
      - wltc3b
      random_segment: true
      init_soc:
      - 0.3
      - 0.95
    eval_env_kwargs:
      init_soc: 0.9
      cycles:
      - wltc3b
    eval_freq: 25000
    checkpoint_freq: 200000
    max_minutes: 27
    policy_kwargs:
      net_arch:
      - 64
      - 64
    reward: env
    bootstrap_on_terminate: false
    terminal_penalty: 0.0
    pretrain: null
    final_model: best
    learning_rate: 0.0003
    buffer_size: 200000
    learning_starts: 10000
    batch_size: 256
    gamma: 0.9
    train_freq: 1
    gradient_steps: 4
    target_entropy: -6.0
