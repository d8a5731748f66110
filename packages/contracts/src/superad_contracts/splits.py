"""The split names of docs/contracts.md (NAVSIM's navtrain / navval / navtest / navhard / navsafe)."""

from __future__ import annotations

#: Every split a scene cache may hold, in generation order (the order seeds the split's scene ids).
SPLITS: tuple[str, ...] = ("navtrain", "navval", "navtest", "navhard", "navsafe")
#: The splits a model is scored on with the NAVSIM protocol (every split but navtrain).
EVAL_SPLITS: tuple[str, ...] = tuple(s for s in SPLITS if s != "navtrain")
