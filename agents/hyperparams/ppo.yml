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
    # Safe residuals (docs/agents.md): the agent sees the online estimates, so that it can tell
    # the rigs where its base is good, and pays for any error it adds over its base
    # (residual_harm, against a shadow episode of the base alone). Cells of an 18-cell
    # diagnostic grid significantly worse than the base: none of these 8, harm 1 10, harm 5 2
    # (docs/agents.md).
    observe_stiffness: true
    observe_friction: true
    residual_weight: 0.05
    residual_harm: 5.0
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
  # The pure-RL recipe (docs/agents.md). Gaussian exploration at 1 kHz (log_std_init -1,
  # learning_rate 3e-4, no normalisation) left the cable slack: 30.24 N on the test set.
  n_envs: 16
  n_timesteps: 3000000
  policy: MlpPolicy
  normalize: reward
  zero_init_actor: false
  use_sde: true               # state-dependent exploration: noise that moves the motor
  sde_sample_freq: 8          # resampled every 8 control periods
  env_kwargs:
    randomize: true
    observe_travel: true      # how far a slack cable has been let out
    # A payout stop 0.5 rad (15 mm of cable) past the end of pre-tension, beyond the least
    # travel of every classical preset (P: -0.37 rad over 32 validation episodes): without it
    # one seed in three let out 45 rad and never found the force again (docs/agents.md).
    payout_limit: 0.5
  learning_rate: 1.0e-4       # 3e-4 (with or without target_kl) reached PD's return, then collapsed
  target_kl: 0.02
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0
