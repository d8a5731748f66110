"""NAVSIM PDMS / EPDMS evaluator for SUPER-AD (numpy, scipy, shapely; no torch)."""

__version__ = "0.1.0"
