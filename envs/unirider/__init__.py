"""unirider: a Gymnasium environment of a human riding a unicycle.

The Iwase-Åström human-unicycle model (Projection Method) runs in a Rust core
(``unirider._core``); this package adds the friendly Python API on top.
"""

from unirider._core import Model, __version__
from unirider import control  # noqa: E402  (baseline controllers, spec §8)

__all__ = ["Model", "__version__"]

# --- Gymnasium registration (env work) ---
from gymnasium.envs.registration import register as _register, registry as _registry  # noqa: E402

from unirider.env import INFO_NAMES, TERMINATION_NAMES, IwaseAstromEnv  # noqa: E402
from unirider.vector import IwaseAstromVectorEnv  # noqa: E402

ENV_ID = "unirider/IwaseAstrom-v0"
if ENV_ID not in _registry:
    _register(
        id=ENV_ID,
        entry_point="unirider.env:IwaseAstromEnv",
        vector_entry_point="unirider.vector:IwaseAstromVectorEnv",
    )


def __getattr__(name: str):  # PEP 562: ``unirider.sb3`` without importing SB3 up front
    if name == "sb3":
        import importlib

        return importlib.import_module("unirider.sb3")
    raise AttributeError(f"module 'unirider' has no attribute {name!r}")


__all__ += ["ENV_ID", "INFO_NAMES", "TERMINATION_NAMES", "IwaseAstromEnv", "IwaseAstromVectorEnv"]
# --- end of registration ---
