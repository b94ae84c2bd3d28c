"""unirider: a Gymnasium environment of a human riding a unicycle.

The Iwase-Åström human-unicycle model (Projection Method) runs in a Rust core
(``unirider._core``); this package adds the friendly Python API on top.
"""

from unirider._core import Model, __version__

__all__ = ["Model", "__version__"]
