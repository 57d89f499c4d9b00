"""HYBON multi-resolution (mu, sigma) stores: build(source, out, ...) and open(path)."""
from ._volstream import hybon as _h

build = _h.build
open = _h.open
Store = _h.Store

__all__ = ["build", "open", "Store"]
