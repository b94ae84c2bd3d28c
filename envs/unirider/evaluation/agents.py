"""Trained agents: the run folder's schema (one place for what a training run writes and the
evaluation reads back), and loading an agent from its SB3 or RLlib run folder.

A run folder (written by a training recipe through ``outputs.staged_run``):

- ``config.json`` (``CONFIG``): every setting of the run. The keys read back here: ``algo``
  (``ppo`` or ``sac``; SB3), ``framework`` (``"rllib"`` for RLlib runs, absent for SB3),
  ``residual`` (a ``policies.RESIDUALS`` name, or an older one), ``action_scale``, ``name``, ``env_config``
  (the environment overrides, e.g. its ``bodies``) and ``versions`` (``versions()``);
- SB3: ``model.zip`` (final), ``best_model.zip``, ``ckpt_<steps>.zip``, each with its
  observation normalisation ``<name>.vecnormalize.pkl`` (``normalizer_path``; ``config.json``'s
  ``normalize`` and ``bare`` say whether the run had one: ``uses_normalizer``);
- RLlib: ``checkpoint/`` (final) and ``checkpoints/iteration_NNNN/``;
- ``manifest.json`` last (``outputs.MANIFEST``): the sha256 of every other file.

A run folder is code (its pickles run when loaded): an agent is loaded only if every file
read matches the manifest, unless trusted (``--trust``).

A shipped agent (``SHIPPED``, the package's ``unirider/agents/<name>/``; ``agent:<name>`` as a
policy) is a folder in the layout ``huggingface_sb3`` pushes to a hub: the model
``<algo>-<env id with / as ->.zip`` (``hub_model_name``), ``vec_normalize.pkl``, ``config.json``
(the run's), ``results.json`` (its test episodes), the model card ``README.md`` and
``manifest.json``, against which every file of the folder is checked on load.

One rule finds a model's normaliser, whichever way the agent is named (``agent:<name>``, the
hub folder's ``.zip``, a run's ``.zip``): ``normalizer_path``. A model whose run trained with a
normaliser is refused when it is missing, never run on raw observations; and every failure to
load an agent is one ``AgentLoadError`` line naming the file.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import pickle
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from unirider.env import scale_actions
from unirider.evaluation.outputs import MANIFEST, ManifestError, read_manifest, verify_files
from unirider.evaluation.policies import (
    BASELINES,
    PLANNERS,
    Policy,
    agent_policy,
    baseline,
    is_baseline,
    own_config,
    planner,
    residual_controller,
)
from unirider.rllib import require_ray

#: Every run's settings, in its folder (or one folder up from an SB3 model in a subfolder).
CONFIG = "config.json"
#: The SB3 model a run ends with, and the best one of its evaluations.
MODEL = "model.zip"
BEST_MODEL = "best_model.zip"
#: ``config.json``'s ``framework`` of an RLlib run (SB3 runs have none).
RLLIB = "rllib"
#: An RLlib run's final checkpoint, and the file that marks a checkpoint folder.
RLLIB_CHECKPOINT = "checkpoint"
RLLIB_CHECKPOINT_FILE = "rllib_checkpoint.json"

TRUST_HINT = (
    "an agent folder is code: its .zip and .vecnormalize.pkl files hold pickles that run when "
    "loaded. Every training run writes manifest.json (the sha256 of every file of the run) into "
    "its run folder; pass --trust (trust=True) only for files you trust"
)


#: A hub folder's normaliser (the name ``huggingface_sb3`` uses; a shipped agent's).
HUB_NORMALIZER = "vec_normalize.pkl"


class UntrustedAgentError(ValueError):
    """An agent whose files are not those listed in its folder's ``manifest.json``."""


class AgentLoadError(ValueError):
    """An agent's file that cannot be read as what it should hold (a truncated zip, a pickle
    that is no normaliser, a missing normaliser): one line naming the file."""


def trained_residual(meta: dict[str, Any], source: object) -> str | None:
    """The in-batch controller a run trained on (its ``residual``, by any accepted name; the
    shipped agents' cards say ``lqr``), read from ``source``'s settings; an unknown one is
    refused rather than ridden without its controller."""
    try:
        return residual_controller(meta.get("residual", "none"))
    except ValueError as e:
        raise AgentLoadError(f"{source}: {e}") from None


def normalizer_path(model_path: Path) -> Path:
    """The observation normaliser of a saved SB3 model, one rule for every layout: the model's
    own ``<stem>.vecnormalize.pkl`` beside it (a training run saves one per model), else the
    folder's ``vec_normalize.pkl`` (a hub folder: one model and its normaliser). The first that
    exists; the model's own name where neither does."""
    own = model_path.with_name(model_path.stem + ".vecnormalize.pkl")
    hub = model_path.with_name(HUB_NORMALIZER)
    return hub if hub.is_file() and not own.is_file() else own


def uses_normalizer(meta: dict) -> bool | None:
    """Whether the SB3 run of ``config.json`` ``meta`` trained with a VecNormalize (its
    ``normalize``, on by default, and not ``bare``); None when there is no run config to say."""
    if not meta:
        return None
    return bool(meta.get("normalize", True)) and not meta.get("bare", False)


def error_line(e: BaseException) -> str:
    """An exception as one line: its type and the first line of its message."""
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def read_json(path: Path) -> dict:
    """A JSON object file (a run's ``config.json``); ``AgentLoadError`` naming it otherwise."""
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise AgentLoadError(f"cannot read {path}: {error_line(e)}") from None
    if not isinstance(value, dict):
        raise AgentLoadError(f"cannot read {path}: not a JSON object")
    return value


def run_config_path(model_path: Path) -> Path | None:
    """The run's ``config.json`` next to the model (or one folder up)."""
    for folder in (model_path.parent, model_path.parent.parent):
        if (folder / CONFIG).is_file():
            return folder / CONFIG
    return None


def versions(framework: str) -> dict[str, str]:
    """The versions a training run records: unirider, its RL ``framework`` (a module name, e.g.
    ``"stable_baselines3"`` or ``"ray"``), gymnasium, torch, numpy, Python and the machine."""
    import gymnasium
    import torch

    import unirider

    return {
        "unirider": unirider.__version__,
        framework: importlib.import_module(framework).__version__,
        "gymnasium": gymnasium.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def limit_torch_threads() -> None:
    """One torch thread for the agents' forward passes (the batch has its own threads), when
    torch is installed at all: the LQR baselines need none of it."""
    if importlib.util.find_spec("torch") is not None:
        import torch

        torch.set_num_threads(1)


# --------------------------------------------------------------------------------------------
# Verifying
# --------------------------------------------------------------------------------------------


def verify_agent_files(model_path: Path, paths: Sequence[Path]) -> None:
    """Raises ``UntrustedAgentError`` unless each of ``paths`` (present or not) agrees with the
    manifest next to the model (or one folder up, as ``config.json``)."""
    for folder in (model_path.parent, model_path.parent.parent):
        if (folder / MANIFEST).is_file():
            return verify_folder_files(folder, paths, model_path)
    raise UntrustedAgentError(f"refusing to load {model_path}: no {MANIFEST} in {model_path.parent}; {TRUST_HINT}")


def verify_folder_files(folder: Path, paths: Sequence[Path], subject: Path) -> None:
    """``verify_agent_files`` against the manifest of the run folder ``folder`` (for agents
    whose files lie deeper in it, as an RLlib checkpoint's); ``subject`` names the agent."""
    try:
        read_manifest(folder)
        verify_files(folder, paths)
    except ManifestError as e:
        raise UntrustedAgentError(f"refusing to load {subject}: {e}; {TRUST_HINT}") from None


# --------------------------------------------------------------------------------------------
# SB3
# --------------------------------------------------------------------------------------------


def load_agent(path: str | Path, trust: bool = False) -> Policy:
    """An SB3 agent of a run folder: PATH.zip, its ``config.json`` and normaliser.

    Unless ``trust``, every file read (the model, its normaliser, ``config.json``) must match the
    run's ``manifest.json``: the model and the normaliser are pickles, loading them runs code.
    The manifest catches files changed or added after training; it is no signature, so a folder
    from someone else is only as trustworthy as its sender.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model at {path}")
    cfg_path = run_config_path(path)
    norm_path = normalizer_path(path)
    if not trust:
        verify_agent_files(path, sb3_files(path))
    meta = read_json(cfg_path) if cfg_path else {}
    algorithm = sb3_algorithm(meta.get("algo", "ppo"), f"the SB3 agent {path}", cfg_path)
    return sb3_policy(algorithm, path, norm_path, meta, meta.get("name") or path.parent.name)


def sb3_files(model_path: Path) -> list[Path]:
    """The files ``load_agent`` reads for the SB3 model at ``model_path`` (present or not): the
    model, its normaliser and the run's ``config.json``."""
    cfg_path = run_config_path(model_path)
    return [model_path, normalizer_path(model_path)] + ([cfg_path] if cfg_path else [])


def sb3_algorithm(algo: str, what: str, source: object) -> type:
    """The SB3 class of ``algo`` ("ppo" or "sac") to load ``what`` with; ``source`` is the file
    that named it (for the error)."""
    try:
        from stable_baselines3 import PPO, SAC
    except ImportError as e:
        raise ModuleNotFoundError(
            f"loading {what} needs stable-baselines3: pip install 'unirider[train]'", name=e.name
        ) from e
    classes = {"ppo": PPO, "sac": SAC}
    if algo not in classes:
        raise ValueError(f"unknown algo {algo!r} in {source} (use ppo or sac)")
    return classes[algo]


def sb3_policy(cls: Any, model_path: Path, norm_path: Path, meta: dict, name: str) -> Policy:
    """The SB3 model of class ``cls`` at ``model_path`` with its normaliser ``norm_path`` as the
    evaluation steps it, on the residual controller and action scale of ``meta`` (files
    already verified). A run that trained with a normaliser (``uses_normalizer``) and has none
    at ``norm_path`` is refused; the policy's ``meta["normalizer"]`` names the file read (None:
    raw observations)."""
    trained_with = uses_normalizer(meta)
    if trained_with and not norm_path.is_file():
        raise AgentLoadError(
            f"refusing to run {model_path} without its observation normaliser: its run trained with one "
            f"(config.json normalize = true) but {norm_path} is missing (a hub folder has {HUB_NORMALIZER}, "
            "a run folder <model>.vecnormalize.pkl)"
        )
    try:
        model = cls.load(model_path, device="cpu")
    except Exception as e:  # SB3 raises what its zip reader, torch or a pickle raises: one line
        raise AgentLoadError(f"cannot load the SB3 model {model_path}: {error_line(e)}") from None
    normalizer = None
    if norm_path.is_file():
        normalizer = load_normalizer(norm_path, model)
    controller = trained_residual(meta, model_path)
    scale = float(meta.get("action_scale") or 1.0)
    meta = {**meta, "normalizer": str(norm_path) if normalizer is not None else None}
    return agent_policy(model, normalizer, controller, name, scale, meta)


def load_normalizer(path: Path, model: Any) -> Any:
    """The VecNormalize pickled at ``path`` (verified), for ``model``'s observations."""
    try:
        with open(path, "rb") as f:
            normalizer = pickle.load(f)
    except Exception as e:  # a truncated or foreign pickle: whatever unpickling raises
        raise AgentLoadError(f"cannot load the observation normaliser {path}: {error_line(e)}") from None
    shape = getattr(getattr(normalizer, "observation_space", None), "shape", None)
    if not callable(getattr(normalizer, "normalize_obs", None)) or shape is None:
        raise AgentLoadError(f"{path} holds a {type(normalizer).__name__}, not an SB3 VecNormalize")
    if shape != model.observation_space.shape:
        raise AgentLoadError(
            f"{path} normalises observations of shape {shape}, the model takes {model.observation_space.shape}"
        )
    normalizer.training = False
    return normalizer


# --------------------------------------------------------------------------------------------
# RLlib
# --------------------------------------------------------------------------------------------


def rllib_run_folder(path: Path) -> Path | None:
    """The RLlib run folder of ``path`` (the folder itself, its ``checkpoint/`` or a periodic
    checkpoint): the nearest folder with a ``config.json`` of that framework."""
    for folder in (path, *path.parents[:3]):
        cfg = folder / CONFIG
        if cfg.is_file():
            try:
                if json.loads(cfg.read_text()).get("framework") == RLLIB:
                    return folder
            except (ValueError, AttributeError):
                return None
    return None


def is_rllib_run(path: str | Path) -> bool:
    """Whether ``path`` is an RLlib run folder or one of its checkpoints."""
    path = Path(path)
    return path.is_dir() and rllib_run_folder(path) is not None


def rllib_checkpoint(path: Path) -> tuple[Path, Path]:
    """(run folder, checkpoint folder) of an RLlib run folder or one of its checkpoints."""
    folder = rllib_run_folder(path) if path.is_dir() else None
    if folder is None:
        raise FileNotFoundError(f"no RLlib run at {path} (a folder written by unirider-rllib, or its checkpoint)")
    checkpoint = folder / RLLIB_CHECKPOINT if path.resolve() == folder.resolve() else path
    if not (checkpoint / RLLIB_CHECKPOINT_FILE).is_file():
        raise FileNotFoundError(f"no RLlib checkpoint at {checkpoint} ({RLLIB_CHECKPOINT_FILE} is missing)")
    return folder, checkpoint


def rllib_files(folder: Path, checkpoint: Path) -> list[Path]:
    """The files ``load_rllib_agent`` reads: the run's ``config.json`` and every file of the checkpoint."""
    return [folder / CONFIG, *sorted(p for p in checkpoint.rglob("*") if p.is_file())]


def load_rllib_agent(path: str | Path, trust: bool = False) -> Policy:
    """The trained policy of an RLlib run folder (its final ``checkpoint/``) or of one of its
    checkpoints, as the evaluation steps it: the mean action of RLlib's module on the raw
    observation, clipped and scaled by the run's ``action_scale``, on the run's residual
    controller.

    Unless ``trust``, every file of the checkpoint and ``config.json`` must match the run's
    ``manifest.json`` (a checkpoint holds pickles: loading it runs code)."""
    path = Path(path)
    folder, checkpoint = rllib_checkpoint(path)
    if not trust:
        verify_folder_files(folder, rllib_files(folder, checkpoint), path)
    meta = read_json(folder / CONFIG)
    require_ray(f"loading the RLlib agent {path}")
    import torch
    from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE, DEFAULT_MODULE_ID
    from ray.rllib.core.columns import Columns
    from ray.rllib.core.rl_module.rl_module import RLModule

    module_path = checkpoint / COMPONENT_LEARNER_GROUP / COMPONENT_LEARNER / COMPONENT_RL_MODULE / DEFAULT_MODULE_ID
    try:
        module = RLModule.from_checkpoint(str(module_path.resolve()))
    except Exception as e:  # a damaged checkpoint: whatever RLlib's loaders raise, as one line
        raise AgentLoadError(f"cannot load the RLlib checkpoint {module_path}: {error_line(e)}") from None
    module.eval()
    dist_cls = module.get_inference_action_dist_cls()
    scale = float(meta.get("action_scale") or 1.0)

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = module.forward_inference({Columns.OBS: torch.as_tensor(np.asarray(obs, np.float32))})
            actions = dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS]).to_deterministic().sample()
        return scale_actions(actions.numpy().astype(np.float64).reshape(obs.shape[0], 3), scale)

    name = meta.get("name") or folder.name
    return Policy(name, trained_residual(meta, folder / CONFIG), act, meta, config=own_config(meta))


# --------------------------------------------------------------------------------------------
# Shipped agents
# --------------------------------------------------------------------------------------------

#: The agents shipped with the package, one folder each (``unirider.agents``).
SHIPPED = Path(__file__).resolve().parents[1] / "agents"
#: A shipped agent's policy spec: ``agent:<name>``.
AGENT_PREFIX = "agent:"
#: A shipped agent's test results (the name ``huggingface_sb3`` uses).
HUB_RESULTS = "results.json"


def hub_model_name(algo: str, env_id: str) -> str:
    """The model file of a hub folder, as ``huggingface_sb3.ModelName(algo, EnvironmentName(env_id)).filename``."""
    return f"{algo}-{env_id.replace('/', '-')}.zip"


def shipped_agents() -> list[str]:
    """The names of the shipped agents (``agent:<name>``), sorted."""
    return sorted(p.name for p in SHIPPED.iterdir() if (p / MANIFEST).is_file()) if SHIPPED.is_dir() else []


def shipped_folder(name: str) -> Path:
    """The folder of the shipped agent ``name``; ``ValueError`` naming the shipped ones if none."""
    if name not in shipped_agents():
        raise ValueError(f"no shipped agent {name!r}: use one of {', '.join(shipped_agents()) or '(none shipped)'}")
    return SHIPPED / name


def load_shipped(name: str, trust: bool = False) -> Policy:
    """The shipped agent ``name`` (``shipped_agents()``) as a policy. Unless ``trust``, every
    file of its folder must match its ``manifest.json``, and no other file may be there."""
    folder = shipped_folder(name)
    if not trust:
        verify_folder_files(folder, sorted(p for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST), folder)
    meta = read_json(folder / CONFIG)
    algo = meta.get("algo", "ppo")
    env_id = meta.get("env_id", "unirider/IwaseAstrom-v1")
    algorithm = sb3_algorithm(algo, f"the agent {name}", folder / CONFIG)
    model = folder / hub_model_name(algo, env_id)
    if not model.is_file():
        raise AgentLoadError(f"the shipped agent {name} has no model {model}")
    return sb3_policy(algorithm, model, normalizer_path(model), meta, name)


# --------------------------------------------------------------------------------------------
# Any policy by name
# --------------------------------------------------------------------------------------------


def load_policy(spec: str, trust: bool = False) -> Policy:
    """A baseline (``trim_lqr``, ``split_lqr``, ``mpc``, ``orbit_lqr``, ``zero``, or an older
    name: ``policies.canonical``), a named planner (``policies.PLANNERS``), ``agent:<name>`` (a shipped agent,
    ``load_shipped``), the path of a trained SB3 model (``.zip``; see ``load_agent``) or an
    RLlib run folder or checkpoint (``load_rllib_agent``)."""
    if not spec.strip():
        raise ValueError(
            f"an empty policy {spec!r} (--policy): use {', '.join(BASELINES)}, agent:NAME, PATH.zip or an RLlib run"
        )
    if is_baseline(spec):
        return baseline(spec)
    if spec in PLANNERS:
        return planner(spec)
    if spec.startswith(AGENT_PREFIX):
        policy = load_shipped(spec[len(AGENT_PREFIX) :], trust)
    elif spec.endswith(".zip") or Path(spec).is_file():
        policy = load_agent(spec, trust)
    elif Path(spec).is_dir():
        if not is_rllib_run(spec):
            raise ValueError(
                f"{spec} is a folder but no RLlib run (unirider-rllib writes one): "
                f"use {', '.join(BASELINES)}, PATH.zip or an RLlib run"
            )
        policy = load_rllib_agent(spec, trust)
    else:
        raise ValueError(
            f"unknown policy {spec!r}: use {', '.join(BASELINES)}, a planner ({', '.join(PLANNERS)}), agent:NAME, "
            "PATH.zip or an RLlib run folder"
        )
    policy.spec, policy.trust = spec, trust
    return policy


def agent_files(spec: str) -> tuple[Path, list[Path]] | None:
    """The folder holding the agent that ``spec`` names and the files in it that
    ``load_policy(spec)`` reads, with the manifest that vouches for them: what another machine
    needs to load the same agent through the same checks (``unirider.evaluation.cluster``).
    None where the spec needs no files: a baseline, a shipped agent (every installation has
    those)."""
    if is_baseline(spec) or spec in PLANNERS or spec.startswith(AGENT_PREFIX):
        return None
    path = Path(spec).absolute()
    if path.is_dir():
        folder, checkpoint = rllib_checkpoint(path)
        files = [*rllib_files(folder, checkpoint), folder / MANIFEST]
    else:
        files = sb3_files(path)
        files += [f / MANIFEST for f in (path.parent, path.parent.parent) if (f / MANIFEST).is_file()][:1]
    files = sorted({p for p in files if p.is_file()})
    return Path(os.path.commonpath([p.parent for p in files])), files


def load_all(policies: Sequence[str | Policy], trust: bool = False) -> list[tuple[str, Policy]]:
    """(source, policy) of every spec, loaded before any is evaluated; a repeated name gets a '."""
    loaded: list[tuple[str, Policy]] = []
    names: set[str] = set()
    for spec in policies:
        policy = load_policy(spec, trust) if isinstance(spec, str) else spec
        while policy.name in names:
            policy.name += "'"
        names.add(policy.name)
        loaded.append((spec if isinstance(spec, str) else policy.name, policy))
    return loaded
