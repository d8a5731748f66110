"""Load a run config from ``configs/<profile>.yaml`` + ``configs/variants/<variant>.yaml`` + dotted overrides.

The layers are applied in that order over the dataclass defaults, and each layer is checked on its own so
an error names the file or override it came from as well as the dotted key.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from superad.config.schema import SuperADConfig
from superad.config.sizes import reject_derived_keys, resolve_sizes, strip_derived
from superad.paths import configs_dir
from superad_contracts.dataclass_tree import ConfigError, deep_merge, flatten, from_tree, set_dotted, to_tree


def known_profiles() -> list[str]:
    """Profile names available under ``configs/`` (the YAML file stems)."""
    return sorted(p.stem for p in configs_dir().glob("*.yaml"))


def known_variants() -> list[str]:
    """Variant names available under ``configs/variants/``."""
    return sorted(p.stem for p in (configs_dir() / "variants").glob("*.yaml"))


def resolve_profile(profile: str | Path) -> Path:
    """The YAML file of a profile given as a name (``cpu``) or a path (``configs/cpu.yaml``)."""
    as_path = Path(profile)
    if as_path.suffix in (".yaml", ".yml") or as_path.parent != Path("."):
        candidates = [as_path, configs_dir().parent / as_path]
        for candidate in candidates:
            if candidate.is_file():
                return candidate.resolve()
        raise ConfigError(f"profile file {str(profile)!r} does not exist (known: {known_profiles()})")
    path = configs_dir() / f"{profile}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown profile {str(profile)!r} (known profiles: {known_profiles()})")
    return path


def resolve_variant(variant: str) -> Path:
    """The YAML file of a named variant; unknown names list the known ones."""
    path = configs_dir() / "variants" / f"{variant}.yaml"
    if not variant or "/" in variant or not path.is_file():
        raise ConfigError(f"unknown variant {variant!r} (known variants: {', '.join(known_variants())})")
    return path


def read_yaml_mapping(path: Path) -> dict[str, Any]:
    """A YAML file that must hold a mapping (an empty file is an empty mapping)."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from err
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return dict(data)


def parse_override(text: str) -> tuple[str, Any]:
    """``"optim.lr=3e-4"`` -> ``("optim.lr", 3e-4)``; the value is parsed as YAML (lists, bools, null)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"override {text!r} is not of the form key=value (e.g. optim.lr=3e-4)")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as err:
        raise ConfigError(f"override {text!r}: value is not valid YAML: {err}") from err
    return key, value


def apply_overrides(tree: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """``tree`` (a config tree, not checked here) with each dotted ``KEY=VALUE`` of ``overrides`` set in
    turn (values parsed by `parse_override`); the caller's ``from_tree`` names a bad key or value."""
    out = dict(tree)
    for text in overrides:
        key, value = parse_override(text)
        out = set_dotted(out, key, value)
    return out


def _apply_layer(tree: dict[str, Any], layer: Mapping[str, Any], source: str) -> dict[str, Any]:
    merged = deep_merge(tree, layer)
    try:
        reject_derived_keys(layer)
        from_tree(SuperADConfig, resolve_sizes(merged))
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from err
    return merged


def load_config(profile: str | Path, *, variant: str, overrides: Sequence[str] = ()) -> SuperADConfig:
    """The run config of ``profile`` (a name like ``cpu`` or a YAML path) with ``variant`` and overrides.

    Raises ``ConfigError`` (a ``ValueError``) naming the file or override and the dotted key when a key is
    unknown or a value is bad, and listing the known names when the profile or variant does not exist.
    """
    profile_path = resolve_profile(profile)
    variant_path = resolve_variant(variant)
    tree: dict[str, Any] = {}
    tree = _apply_layer(tree, read_yaml_mapping(profile_path), str(profile_path))
    tree = _apply_layer(tree, {"profile": profile_path.stem}, "profile name")
    variant_layer = read_yaml_mapping(variant_path)
    tree = _apply_layer(tree, variant_layer, str(variant_path))
    tree = _apply_layer(tree, {"variant": {"name": variant}}, "variant name")
    for text in overrides:
        key, value = parse_override(text)
        tree = _apply_layer(tree, set_dotted({}, key, value), f"override {text!r}")
    return from_tree(SuperADConfig, resolve_sizes(tree))


def config_to_dict(cfg: SuperADConfig) -> dict[str, Any]:
    """The config as a tree of primitives (YAML-, JSON- and checkpoint-safe); shared sizes once."""
    return strip_derived(to_tree(cfg))


def config_from_dict(tree: Mapping[str, Any]) -> SuperADConfig:
    """Rebuild a config from ``config_to_dict`` output (e.g. a checkpoint's hyperparameters)."""
    return from_tree(SuperADConfig, resolve_sizes(tree))


def config_to_yaml(cfg: SuperADConfig) -> str:
    """The resolved config as YAML text (what goes into MLflow as ``config.yaml``)."""
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=False)


def flat_params(cfg: SuperADConfig) -> dict[str, str]:
    """Dotted key -> string value of every leaf, for MLflow params."""
    flat = flatten(config_to_dict(cfg))
    return {k: json.dumps(v) if isinstance(v, list | dict) else str(v) for k, v in flat.items()}


def config_fingerprint(cfg: SuperADConfig) -> str:
    """A short stable hash of everything that determines a run's result (logging settings excluded)."""
    tree = config_to_dict(cfg)
    tree.pop("logging", None)
    return hashlib.sha256(json.dumps(tree, sort_keys=True).encode()).hexdigest()[:12]
