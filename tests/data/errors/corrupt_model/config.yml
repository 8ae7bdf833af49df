algo: ppo
env_id: exo_env/BowdenForceResidual-v0
hyperparams:
  env_kwargs: {randomize: true}
