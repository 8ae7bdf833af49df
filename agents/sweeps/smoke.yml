# A two-trial sweep with a tiny budget, to check a Ray installation (about a minute).
name: smoke
algos: [ppo]
env_ids: [exo_env/BowdenForceResidual-v0]
seeds: [0]
timesteps: 2048
grid:
  env_kwargs.residual_scale: [0.5, 1.0]
  n_steps: [128]
  batch_size: [64]
n_envs: 4
eval_freq: 1024
eval_episodes: 2
test_episodes: 8
