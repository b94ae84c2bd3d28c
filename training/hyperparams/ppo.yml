# PPO's shipped defaults, in the RL Zoo's format: one entry per task (the residual variants as
# "<task>-residual-<controller>"), read by `python -m training.train --algo ppo` as its
# defaults; any flag overrides its setting. Keys as in rl-baselines3-zoo's hyperparams/*.yml;
# `action_scale` and `env_kwargs` (the environment's `config`) are unirider's.
# Measured in the README ("Learning from scratch"); environment unirider/IwaseAstrom-v1.

# 256 riders stepped together, a short rollout (16 steps each: 4096 transitions) and 4
# minibatches of 1024 at a rate of 1e-3 falling linearly to 0: each policy call and each update
# is large, and the policy is updated often. It passes the trim LQR's validation survival after
# 0.55M steps (median of three seeds, 26 CPU seconds) where 16 riders × 256 steps at 3e-4 took
# about 0.8M steps at more than twice the CPU per step, and it stays there to the end: the final
# policies ride 97-99 % of the test episodes (docs/results.md, "A learner in 90 seconds"). The
# constant rate passed sooner (0.45M) but one seed's final policy rode 96.5 %.
ride:
  n_envs: 256
  n_timesteps: !!float 8e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: lin_1e-3
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  # A small initial exploration noise (σ = e^-1.5 = 0.22 of τmax): SB3's σ = 1 (±150 N·m)
  # throws the rider off within a few control steps.
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

balance:
  n_envs: 16
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# The agent's action is added to the in-batch trim LQR's command, scaled by 0.3 (±45 N·m): the
# LQR's failures are start transients that need more authority than 0.1 (±15 N·m) gave (93.5 %
# against 99 % of the test episodes, seed 0; README).
ride-residual-trim_lqr:
  n_envs: 16
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: true
  action_scale: 0.3
  learning_rate: !!float 3e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# The earlier ride recipe (16 riders × 256 steps, rate 3e-4) on the cruise task (2–5 m/s from
# the speed's orbit), with 1M steps: the trainings in docs/results.md ("Cruise") used it; the
# 256-rider ride recipe above has not been tried on cruise yet.
cruise:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  n_steps: 256
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# Riding with muscles (`actuator = "muscle"`: the action is each muscle pair's excitation, the
# torque follows through first-order activations, 15 ms up and 50 ms down, and the observation
# holds the six activations): `python -m training.train --task ride --actuator muscle`. The
# 256-rider ride recipe above, given 3M steps: after the ride entry's 0.8M it rides no
# validation episode; validation survival rises from 0 at 1.0M steps to 0.84 at 1.05M and holds
# 0.94-1.0 from 1.1M (seed 0; docs/results.md, "Riding with muscles"), so the run's validation
# pick is taken from a long plateau. The linear rate's decay is over the whole 3M.
ride-muscle:
  n_envs: 256
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: lin_1e-3
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs:
    actuator: muscle
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# Cruise with muscles (`python -m training.train --task cruise --actuator muscle`): the same
# 256-rider recipe and 3M steps as ride-muscle, not the cruise entry's 16 riders; validation
# survival is 0 until 0.6M steps, 0.59 at 0.7M and 1.0 from 0.8M to the end (seed 0;
# docs/results.md, "Cruise with muscles").
cruise-muscle:
  n_envs: 256
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: lin_1e-3
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs:
    actuator: muscle
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# The push and track tasks: the 256-rider ride recipe above, with 1.5M steps (pushes and
# changes of speed take longer to learn than riding one speed), on the tasks' own presets
# (pushes of 0-20 N·s about every 2 s; reference changes 0-1.5 m/s about every 3 s). The
# suite tests on held-out bodies and the whole 0-40 N·s range (`unirider.evaluation.suite`).
push:
  n_envs: 256
  n_timesteps: !!float 1.5e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: lin_1e-3
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

track:
  n_envs: 256
  n_timesteps: !!float 1.5e6
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: lin_1e-3
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# Residual PPO on push and track: the push/track recipe above (256 riders, 1.5M steps) with the
# ride residual's action scale (0.3: ±45 N·m on top of the in-batch trim LQR, which schedules on
# the current reference on track) and its smaller initial noise (σ = e^-1 = 0.37 of the scale).
# Measured in docs/results.md ("PPO from scratch and residual PPO on push and track"): below
# PPO from scratch on both tasks.
push-residual-trim_lqr:
  n_envs: 256
  n_timesteps: !!float 1.5e6
  policy: 'MlpPolicy'
  normalize: true
  action_scale: 0.3
  learning_rate: lin_1e-3
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

track-residual-trim_lqr:
  n_envs: 256
  n_timesteps: !!float 1.5e6
  policy: 'MlpPolicy'
  normalize: true
  action_scale: 0.3
  learning_rate: lin_1e-3
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

# One policy on every task of the suite (`--task suite`, `training.mixture`): one native batch
# per task side by side, every task but cruise on the training bodies (a 9 × 9 grid of
# 1.20–2.00 m × 25–145 kg that shares no height or mass with the suite's held-out grid).
suite:
  n_envs: 256
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: true
  mixture: {balance: 1, ride: 1, push: 1, track: 1, cruise: 1}
  eval_freq: 250000
  eval_episodes: 16
  learning_rate: lin_1e-3
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.5, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
