"""Training recipes and the project's studies for the unirider environment, run from a checkout.

The main jobs live in the installed package (``unirider.evaluation``, ``unirider.evaluation.compare``,
``unirider.evaluation.figures``, ``unirider.rllib``, with the policies, roll-outs, metrics, statistics and
reports under them); the commands here are the recipes on top, each a module run with
``python -m``:

- ``training.train``: PPO or SAC (Stable-Baselines3) on the native VecEnv, optionally residual on an LQR;
- ``training.rllib``: PPO with Ray RLlib, on one machine or a Ray cluster (``unirider.rllib``);
- ``training.paper``: the paper's scenario (θ̇w(0) = 10π rad/s from the upright posture);
- ``training.main``: a short version of all of it (the README's main command);
- ``tools.lqr_report``, ``tools.mpc_grid``, ``tools.benchmark``, ``tools.soak``,
  ``tools.doc_tables``: the README's tables, the benchmark, the soak and the generated docs;
- ``training.evaluate``, ``training.compare``, ``training.figures``: the package's commands
  under their earlier names (``python -m unirider.evaluation`` … are the same).
"""
