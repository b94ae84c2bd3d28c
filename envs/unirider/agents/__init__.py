"""The trained agents shipped with unirider, ready to ride without training.

    from unirider import agents
    agents.list()   # ['ppo-cruise', 'ppo-push', 'ppo-ride', 'ppo-ride-residual-lqr', 'ppo-track']
    policy = agents.load("ppo-ride")    # a policy that unirider.evaluation takes
    evaluate([policy, "trim_lqr"], episodes=50, out=None)

or ``python -m unirider.evaluation --policy agent:ppo-ride``. Each agent is a folder here in
the layout ``huggingface_sb3`` pushes to the Hugging Face Hub (``folder(name)``): the SB3 model,
its ``vec_normalize.pkl``, the run's ``config.json``, ``results.json`` (its test episodes),
the model card ``README.md`` and ``manifest.json``. Loading checks every file of the folder
against the manifest (the model and the normaliser are pickles: loading them runs code).
Loading needs stable-baselines3 (``pip install 'unirider[train]'``).

This module belongs to the evaluation toolkit (it loads through ``unirider.evaluation``): the
environment front (``import unirider``) never imports it.
"""

from __future__ import annotations

import json
from typing import Any

from unirider.evaluation.agents import HUB_RESULTS, load_shipped, shipped_agents, shipped_folder
from unirider.evaluation.policies import Policy

__all__ = ["folder", "list", "load", "results"]

list = shipped_agents  # noqa: A001 (the name users reach for: unirider.agents.list())
folder = shipped_folder


def load(name: str, trust: bool = False) -> Policy:
    """The shipped agent ``name`` as a policy (``trust``: skip the manifest check)."""
    return load_shipped(name, trust)


def results(name: str) -> dict[str, Any]:
    """The agent's ``results.json``: its test episodes' survival, length and return with
    their 95 % intervals, and the episodes the tests re-run."""
    return json.loads((shipped_folder(name) / HUB_RESULTS).read_text())
