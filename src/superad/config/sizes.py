"""The sizes several packages must agree on, stated once (``sizes:``) and copied into the package configs.

A run config states the BEV grid, the vector-map sizes, the agent rows and the embedding width once, in
``sizes``; resolving a config tree (``resolve_sizes``) writes them into every package key that holds a
copy (``DERIVED``), so the packages cannot disagree. Those package keys are not user settings: a layer
that sets one is rejected with the ``sizes`` key to set instead, and ``config_to_dict`` leaves them out.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from superad_contracts import NUM_POSES, BEVGrid
from superad_contracts.dataclass_tree import ConfigError, flatten, from_tree, set_dotted, to_tree


@dataclass
class SharedSizes:
    """Sizes that cross package boundaries (docs/contracts.md); the defaults are the ``cpu`` profile."""

    grid: BEVGrid = field(default_factory=BEVGrid)
    """The BEV grid of the scene targets (``scenes.bev``) and of every perception raster."""
    map_elements: int = 40
    """E: vector-map rows the scenes write (``scenes.map_elements``) and perception predicts."""
    map_points: int = 20
    """P: points per map polyline, in the targets (``scenes.map_points``) and the predictions."""
    max_agents: int = 30
    """Agent rows of a sample (``scenes.max_agents``) = perception's detection queries."""
    embed_dim: int = 64
    """C: channels of perception's BEV features and agent queries = the planner's input channels."""


#: Package-config key (dotted) -> the ``SharedSizes`` field it is a copy of.
DERIVED: dict[str, str] = {
    "scenes.bev": "grid",
    "perception.grid": "grid",
    "scenes.map_elements": "map_elements",
    "perception.num_map_elements": "map_elements",
    "scenes.map_points": "map_points",
    "perception.num_map_points": "map_points",
    "scenes.max_agents": "max_agents",
    "perception.num_det_queries": "max_agents",
    "perception.embed_dim": "embed_dim",
    "planner.feature_channels": "embed_dim",
}
#: Package-config keys fixed by the contracts themselves rather than by a size of the run.
CONTRACT_FIXED: dict[str, Any] = {"planner.num_poses": NUM_POSES}


def _source(key: str) -> str:
    if key in DERIVED:
        return f"'sizes.{DERIVED[key]}' (stated once for every package)"
    return "the contracts (superad_contracts)"


def reject_derived_keys(layer: Mapping[str, Any]) -> None:
    """Raise ``ConfigError`` if a config layer sets a key that resolution derives."""
    for dotted in flatten(layer):
        for key in (*DERIVED, *CONTRACT_FIXED):
            if dotted == key or dotted.startswith(key + "."):
                raise ConfigError(f"'{dotted}': derived from {_source(key)}; set that instead")


def resolve_sizes(tree: Mapping[str, Any]) -> dict[str, Any]:
    """``tree`` with every derived package key written from its ``sizes`` (defaults where unset)."""
    reject_derived_keys(tree)
    sizes = to_tree(from_tree(SharedSizes, tree.get("sizes", {}), path="sizes"))
    resolved = dict(tree)
    for key, name in DERIVED.items():
        resolved = set_dotted(resolved, key, sizes[name])
    for key, value in CONTRACT_FIXED.items():
        resolved = set_dotted(resolved, key, value)
    return resolved


def strip_derived(tree: Mapping[str, Any]) -> dict[str, Any]:
    """A resolved tree without its derived package keys (what a user would write)."""
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in tree.items()}
    for key in (*DERIVED, *CONTRACT_FIXED):
        section, leaf = key.split(".")
        if isinstance(out.get(section), dict):
            out[section].pop(leaf, None)
    return out
