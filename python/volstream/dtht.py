"""DTHT differential time-histogram stores: build(series, out, ...) and open(path)."""
from ._volstream import dtht as _d

build = _d.build
open = _d.open
Store = _d.Store
Player = _d.Player

__all__ = ["build", "open", "Store", "Player"]
