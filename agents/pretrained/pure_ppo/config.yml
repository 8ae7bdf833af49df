algo: ppo
env_id: exo_env/BowdenForce-v0
seed: 1
hyperparams:
  n_envs: 16
  n_timesteps: 3000000
  policy: MlpPolicy
  normalize: reward
  zero_init_actor: false
  use_sde: true
  sde_sample_freq: 8
  env_kwargs:
    randomize: true
    observe_travel: true
    payout_limit: 0.5
  learning_rate: 0.0001
  target_kl: 0.02
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -2.0
eval_freq: 200000
eval_episodes: 8
checkpoint_freq: 50000
command: python -m agents.train --algo ppo --env exo_env/BowdenForce-v0 --seed 1 --threads
  1 --no-progress --out /tmp/rl/PL1 --eval-freq 200000
train_seeds: env i starts from seed 10000 + i
eval_seeds: 'held-out: env i starts from seed 1000000000 + i'
versions:
  exo_env: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.16.0+cu132
  gymnasium: 1.4.0
  python: 3.11.7
wall_time_s: 1333.0
timesteps: 3002368
