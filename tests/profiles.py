"""The named run profiles (``configs/<name>.yaml``, resolved) for tests of the packages.

The packages have no profile tables of their own: a profile's sizes are stated once, in the root
configs, so a package test that wants "the smoke perception model" asks for it here.
"""

from __future__ import annotations

from functools import cache

from superad.config import SuperADConfig, load_config


@cache
def run_config(name: str) -> SuperADConfig:
    """The resolved config of profile ``name`` (variant ``full``; package sections do not depend on it)."""
    return load_config(name, variant="full")
