# PPO hyperparameters keyed by environment id (read with yaml.safe_load; no code is evaluated).
exo_env/BowdenForceResidual-v0:
  n_envs: 16
  n_timesteps: 3000000        # about 4 minutes on 2 cores
  policy: MlpPolicy
  # Returns normalised (observations are already O(1) by construction): the randomised
  # episodes' returns differ by orders of magnitude, and without it seeds diverged (test RMSE
  # 7.8 / 10.8 / 11.2 N at α = 0.5; with it 8.0 / 8.0 / 7.8 N).
  normalize: reward
  zero_init_actor: true       # start exactly at the base controller (Silver et al. 2018)
  env_kwargs:
    randomize: true
    residual_scale: 1.0       # with reward normalisation, 3 seeds: α = 0.5 7.9 N, α = 1.0 6.7 N
  learning_rate: 3.0e-4
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0        # a small initial residual noise: exploration around the base

exo_env/BowdenForce-v0:
  n_envs: 16
  n_timesteps: 3000000
  policy: MlpPolicy
  normalize: false
  zero_init_actor: false
  env_kwargs:
    randomize: true
  learning_rate: 3.0e-4
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
