"""Procedural driving world with NAVSIM's data contract: maps, traffic, expert, rendered cameras."""

__version__ = "0.1.0"
