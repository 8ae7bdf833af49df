# SAC hyperparameters keyed by environment id (read with yaml.safe_load; no code is evaluated).
exo_env/BowdenForceResidual-v0:
  n_envs: 8
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: false
  zero_init_actor: true
  critic_warmup: 5000         # actions held at zero (the base controller) while the critic learns
  env_kwargs:
    randomize: true
    residual_scale: 0.2
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]

exo_env/BowdenForce-v0:
  n_envs: 8
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: false
  zero_init_actor: false
  env_kwargs:
    randomize: true
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  train_freq: 8
  gradient_steps: 4
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
