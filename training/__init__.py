"""Training recipes for the unirider environment, run from a checkout with ``python -m training.<name>``:

- ``training.train``: PPO or SAC (Stable-Baselines3) on the native VecEnv, optionally residual on an LQR
  (its shipped settings: ``training/hyperparams``, read by ``training.zoo``);
- ``training.paper``: the paper's scenario (θ̇w(0) = 10π rad/s from the upright posture);
- ``training.curves``: learning curves of several runs;
- ``training.main``: a short version of all of it (the README's main command).

PPO with Ray RLlib is the installed command ``unirider-rllib``; the evaluation, comparison and
figures are the installed ``unirider.evaluation`` toolkit; the studies (benchmark, soak, doc
tables, LQR report, planner grid, adversaries) are in ``tools/``.
"""
