"""Typed run configs: profiles + variants + dotted overrides (``load_config``) and their primitive trees."""

from __future__ import annotations

from superad.config.loading import (
    config_fingerprint,
    config_from_dict,
    config_to_dict,
    config_to_yaml,
    flat_params,
    known_profiles,
    known_variants,
    load_config,
)
from superad.config.schema import (
    DataConfig,
    EvalConfig,
    LoggingConfig,
    LossConfig,
    OptimConfig,
    SplitSizes,
    SuperADConfig,
    TrainerConfig,
    VariantConfig,
    uses_sigma,
)
from superad_contracts.dataclass_tree import ConfigError

__all__ = [
    "ConfigError",
    "DataConfig",
    "EvalConfig",
    "LoggingConfig",
    "LossConfig",
    "OptimConfig",
    "SplitSizes",
    "SuperADConfig",
    "TrainerConfig",
    "VariantConfig",
    "config_fingerprint",
    "config_from_dict",
    "config_to_dict",
    "config_to_yaml",
    "flat_params",
    "known_profiles",
    "known_variants",
    "load_config",
    "uses_sigma",
]
