algo: ppo
env_id: exo_env/BowdenForceResidual-v0
seed: 0
hyperparams:
  n_envs: 16
  n_timesteps: 3000000
  policy: MlpPolicy
  normalize: reward
  zero_init_actor: true
  env_kwargs:
    randomize: true
    residual_scale: 1.0
    observe_stiffness: true
    observe_friction: true
    residual_weight: 0.05
    residual_harm: 1.0
    base: dob_ffpd_adaptive_robust
    residual_gate: 2.0
  learning_rate: lin_3e-4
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
command: python -m agents.train --algo ppo --env exo_env/BowdenForceResidual-v0 --seed
  0 --threads 1 --no-progress --out /tmp/rl2/L0 --set env_kwargs.base=dob_ffpd_adaptive_robust
  --set env_kwargs.observe_stiffness=true --set env_kwargs.observe_friction=true --set
  env_kwargs.residual_weight=0.05 --set env_kwargs.residual_gate=2.0 --set env_kwargs.residual_harm=1.0
  --set learning_rate=lin_3e-4 --eval-freq 200000
train_seeds: env i starts from seed 0 + i
eval_seeds: 'held-out: env i starts from seed 1000000000 + i'
versions:
  exo_env: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.16.0+cu132
  gymnasium: 1.4.0
  python: 3.11.7
wall_time_s: 612.7
timesteps: 3002368
deployment:
  residual_error_floor: 0.5
  residual_error_window: 1.0
  residual_gate_latch: true
  residual_monitor_rate: 2.0
  residual_monitor_split: true
