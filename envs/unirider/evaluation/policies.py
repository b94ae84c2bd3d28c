"""What rides: the baselines, trained SB3 agents, and loading an agent from its run folder.

A policy is an in-batch controller (or none) plus an action per observation. The command lines
name the controllers in one vocabulary (``CONTROLLERS``): ``--policy lqr`` is the baseline of
the trim-scheduled LQR, ``--residual lqr`` puts an agent on top of it.

A run folder is code (its pickles run when loaded): ``train`` closes it with ``manifest.json``,
the sha256 of every file, and ``load_agent`` refuses files that do not match it unless trusted.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from unirider.evaluation.outputs import write_json

#: The command lines' controller names → the in-batch controller that produces the command.
CONTROLLERS: dict[str, str] = {"lqr": "trim_lqr", "split-lqr": "split_lqr", "mpc": "mpc"}

#: Baseline names → the in-batch controller that produces the command (the action is then 0).
BASELINES: dict[str, str | None] = {**CONTROLLERS, "zero": None}

#: ``--residual`` names → in-batch controllers (``none``: the agent alone). Not the planner: it
#: is the measured ceiling, and a residual on it would train at its cost per step.
RESIDUALS: dict[str, str | None] = {"none": None, **{k: v for k, v in CONTROLLERS.items() if v != "mpc"}}


@dataclass
class Policy:
    """Something that rides: an in-batch controller (or none) plus an action per observation.

    The applied command is ``controller(state) + action · τmax`` (the environment clips it), so a
    baseline is its controller with a zero action, and a residual agent is the controller with
    the agent's action.
    """

    name: str
    controller: str | None
    act: Callable[[np.ndarray], np.ndarray]
    #: The configuration the policy was trained with (for agents), shown in the summary.
    meta: dict[str, Any] = field(default_factory=dict)


def zero_action(obs: np.ndarray) -> np.ndarray:
    return np.zeros((obs.shape[0], 3))


def baseline(name: str) -> Policy:
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r} (use one of {', '.join(BASELINES)} or a .zip path)")
    return Policy(name, BASELINES[name], zero_action)


def scale_actions(actions: np.ndarray, scale: float) -> np.ndarray:
    """The environment's action for an agent's: clipped to [-1, 1], times ``action_scale``
    (a residual agent acts on a fraction of the torque limits)."""
    return np.clip(actions, -1.0, 1.0) * scale


def agent_policy(
    model: Any, normalizer: Any | None, controller: str | None, name: str, scale: float = 1.0, meta: dict | None = None
) -> Policy:
    """An SB3 model as evaluated: deterministic actions on its normalised observations (its
    VecNormalize, if any), scaled (``scale_actions``), on the residual ``controller``."""

    def act(obs: np.ndarray) -> np.ndarray:
        x = normalizer.normalize_obs(obs) if normalizer is not None else obs
        actions, _ = model.predict(x, deterministic=True)
        return scale_actions(np.asarray(actions, dtype=np.float64).reshape(obs.shape[0], 3), scale)

    return Policy(name, controller, act, meta or {})


# --------------------------------------------------------------------------------------------
# Run folders: where ``train`` puts an agent, and the manifest of what it wrote
# --------------------------------------------------------------------------------------------


def normalizer_path(model_path: Path) -> Path:
    """Where ``train`` stores the observation normalisation of a saved model."""
    return model_path.with_name(model_path.stem + ".vecnormalize.pkl")


def run_config_path(model_path: Path) -> Path | None:
    """The ``config.json`` written by ``train`` next to the model (or one folder up)."""
    for folder in (model_path.parent, model_path.parent.parent):
        if (folder / "config.json").is_file():
            return folder / "config.json"
    return None


#: The file ``train`` writes last in a run folder: the sha256 of every other file in it.
MANIFEST = "manifest.json"

TRUST_HINT = (
    "an agent folder is code: its .zip and .vecnormalize.pkl files hold pickles that run when "
    "loaded. training.train writes manifest.json (the sha256 of every file of the run) into each "
    "run folder; pass --trust (trust=True) only for files you trust"
)


class UntrustedAgentError(ValueError):
    """An agent whose files are not those listed in its folder's ``manifest.json``."""


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(folder: Path) -> Path:
    """Writes ``folder/manifest.json``: the sha256 of every file under ``folder`` (written last)."""
    files = {
        p.relative_to(folder).as_posix(): sha256_file(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.relative_to(folder).as_posix() != MANIFEST
    }
    path = folder / MANIFEST
    write_json(path, {"format": 1, "hash": "sha256", "files": files})
    return path


def _manifest_of(model_path: Path) -> tuple[Path, dict[str, str]]:
    """(folder, files) of the manifest next to the model (or one folder up, as ``config.json``)."""
    for folder in (model_path.parent, model_path.parent.parent):
        path = folder / MANIFEST
        if path.is_file():
            try:
                files = json.loads(path.read_text())["files"]
            except (ValueError, KeyError, TypeError) as e:
                raise UntrustedAgentError(f"refusing to load {model_path}: unreadable {path} ({e}); {TRUST_HINT}") from None
            if not isinstance(files, dict):
                raise UntrustedAgentError(f"refusing to load {model_path}: unreadable {path}; {TRUST_HINT}")
            return folder, files
    raise UntrustedAgentError(f"refusing to load {model_path}: no {MANIFEST} in {model_path.parent}; {TRUST_HINT}")


def verify_agent_files(model_path: Path, paths: Sequence[Path]) -> None:
    """Raises ``UntrustedAgentError`` unless each of ``paths`` (present or not) agrees with the
    manifest: listed and present with the listed sha256, or neither listed nor present."""
    folder, files = _manifest_of(model_path)
    _verify(folder, files, paths, model_path)


def verify_folder_files(folder: Path, paths: Sequence[Path], subject: Path) -> None:
    """``verify_agent_files`` against the manifest of the run folder ``folder`` (for agents
    whose files lie deeper in it, as an RLlib checkpoint's); ``subject`` names the agent."""
    path = folder / MANIFEST
    if not path.is_file():
        raise UntrustedAgentError(f"refusing to load {subject}: no {MANIFEST} in {folder}; {TRUST_HINT}")
    try:
        files = json.loads(path.read_text())["files"]
    except (ValueError, KeyError, TypeError) as e:
        raise UntrustedAgentError(f"refusing to load {subject}: unreadable {path} ({e}); {TRUST_HINT}") from None
    if not isinstance(files, dict):
        raise UntrustedAgentError(f"refusing to load {subject}: unreadable {path}; {TRUST_HINT}")
    _verify(folder, files, paths, subject)


def _verify(folder: Path, files: dict[str, str], paths: Sequence[Path], subject: Path) -> None:
    for path in paths:
        try:
            key = path.resolve().relative_to(folder.resolve()).as_posix()
        except ValueError:
            key = None
        listed = files.get(key) if key is not None else None
        if not path.is_file() and listed is None:
            continue
        if listed is None:
            problem = f"{path} is not in {folder / MANIFEST}"
        elif not path.is_file():
            problem = f"{path} is listed in {folder / MANIFEST} but missing"
        elif sha256_file(path) != listed:
            problem = f"{path} does not match its sha256 in {folder / MANIFEST}"
        else:
            continue
        raise UntrustedAgentError(f"refusing to load {subject}: {problem}; {TRUST_HINT}")


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def load_agent(path: str | Path, trust: bool = False) -> Policy:
    """An agent saved by ``training.train``: PATH.zip, its ``config.json`` and normaliser.

    Unless ``trust``, every file read (the model, its normaliser, ``config.json``) must match the
    run's ``manifest.json``: the model and the normaliser are pickles, loading them runs code.
    The manifest catches files changed or added after training; it is no signature, so a folder
    from someone else is only as trustworthy as its sender.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model at {path}")
    cfg_path = run_config_path(path)
    if not trust:
        verify_agent_files(path, [path, normalizer_path(path)] + ([cfg_path] if cfg_path else []))
    meta = json.loads(cfg_path.read_text()) if cfg_path else {}
    algo = meta.get("algo", "ppo")
    from stable_baselines3 import PPO, SAC

    classes = {"ppo": PPO, "sac": SAC}
    if algo not in classes:
        raise ValueError(f"unknown algo {algo!r} in {cfg_path} (use ppo or sac)")
    model = classes[algo].load(path, device="cpu")
    normalizer = None
    if normalizer_path(path).is_file():
        with open(normalizer_path(path), "rb") as f:
            normalizer = pickle.load(f)
        normalizer.training = False
    controller = RESIDUALS.get(meta.get("residual", "none"))
    name = meta.get("name") or path.parent.name
    scale = float(meta.get("action_scale") or 1.0)
    return agent_policy(model, normalizer, controller, name, scale, meta)


def load_policy(spec: str, trust: bool = False) -> Policy:
    """``lqr``, ``split-lqr``, ``zero``, the path of a trained SB3 model (``.zip``; see
    ``load_agent``) or an RLlib run folder or checkpoint (``unirider.rllib.load_agent``)."""
    if spec in BASELINES:
        return baseline(spec)
    if spec.endswith(".zip") or Path(spec).is_file():
        return load_agent(spec, trust)
    if Path(spec).is_dir():
        from unirider import rllib

        if rllib.is_rllib_run(spec):
            return rllib.load_agent(spec, trust)
        raise ValueError(f"{spec} is a folder but no RLlib run (python -m unirider.rllib writes one): use {', '.join(BASELINES)}, PATH.zip or an RLlib run")
    raise ValueError(f"unknown policy {spec!r}: use {', '.join(BASELINES)}, PATH.zip or an RLlib run folder")
