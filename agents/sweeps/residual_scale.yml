# Residual PPO on DOB+FFPD: three seeds at two residual scales (exo-sweep agents/sweeps/residual_scale.yml).
name: residual-scale
algos: [ppo]
env_ids: [exo_env/BowdenForceResidual-v0]
seeds: [0, 1, 2]
timesteps: 3000000
grid:
  env_kwargs.residual_scale: [0.5, 1.0]
eval_freq: 20000
eval_episodes: 8
test_episodes: 64
