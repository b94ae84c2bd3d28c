# SAC's shipped defaults, in the RL Zoo's format (see ppo.yml): one entry per task, read by
# `python -m training.train --algo sac` as its defaults; any flag overrides its setting.
# Measured in the README ("Learning from scratch"); environment unirider/IwaseAstrom-v1.

ride:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.ReLU, net_arch=[64, 64])"

balance:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.ReLU, net_arch=[64, 64])"

ride-residual-trim_lqr:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  action_scale: 0.1
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-1.0, activation_fn=nn.ReLU, net_arch=[64, 64])"
