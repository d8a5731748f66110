"""SUPER-AD camera-only BEV perception: backbone, BEV encoder, uncertainty heads, S_safe read-out."""

__version__ = "0.1.0"
