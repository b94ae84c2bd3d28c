"""The evaluation toolkit, built on the environment front (``unirider``) and never imported by it.

Its modules, bottom first; each imports only the front and the modules above it in this list
(``tests/test_imports.py`` keeps it so):

- ``outputs``: strict JSON, atomic files, output folders under one rule, run-folder manifests;
- ``streams``: seeds, the three disjoint streams of episodes, and their command-line arguments;
- ``stats``: Wilson, Newcombe, McNemar, bootstrap and IQM intervals (numpy only);
- ``policies``: what rides (baselines, agents as policies) and the command lines' controller names;
- ``rollouts``: a policy's episodes on fixed seeds, recorded step by step;
- ``metrics``: an episode's measures, their summary with intervals, a policy's episodes measured;
- ``tables``: the Markdown and CSV tables;
- ``compare``: paired comparisons and the aggregate over training seeds (``unirider-compare``);
- ``agents``: the run folder's schema, loading SB3, RLlib and shipped agents safely (then
  ``unirider.agents``, the shipped agents' front door, in the toolkit's layers too);
- ``cluster``: a command's chunks of episodes as tasks on a Ray cluster (``--ray``);
- ``train_rllib``: PPO with Ray RLlib (``unirider-rllib``);
- ``bodies``: survival over a grid of bodies (``unirider-bodies``);
- ``figures``: the paper's figures for one episode, with its GIF or MP4 (``unirider-figures``);
- ``datasets``: Minari datasets of a policy's episodes (``unirider-evaluate dataset``);
- ``push_curve``: survival against one push's impulse (``unirider-evaluate push-curve``);
- ``suite``: every task's test episodes, one table and one score (``unirider-evaluate suite``);
- ``cli``: the evaluation itself (``evaluate``) and the one command line over it and the
  subcommands above (``SUBCOMMANDS``): ``unirider-evaluate`` and ``python -m unirider.evaluation``.
"""
