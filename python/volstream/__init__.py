"""volstream from Python: volumes, HYBON and DTHT stores, and the renderer, on numpy arrays.

Arrays are numpy (z, y, x) in C order (x fastest, as in the files); dims, spacing, origin and
level dims are (x, y, z) tuples, as the CLI prints them. Every engine failure raises
volstream.Error with the engine's one-line message; builds stopped by their progress callback
or by Ctrl-C raise volstream.Cancelled. Builds, reads and renders release the GIL.
"""
import os as _os

# PoCL's CPU workers pinned to cores, as the CLI does, before the engine's first OpenCL call;
# a value the user set (POCL_AFFINITY=0) wins.
_os.environ.setdefault("POCL_AFFINITY", "1")

from ._volstream import Error, Cancelled, Interrupted, Volume, Renderer, open  # noqa: E402
from . import hybon, dtht  # noqa: E402

__all__ = ["Error", "Cancelled", "Interrupted", "Volume", "Renderer", "open", "hybon", "dtht"]
