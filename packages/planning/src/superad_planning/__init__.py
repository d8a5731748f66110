"""SUPER-AD planner: anchors, truncated diffusion decoder, uncertainty-aware candidate scoring."""

__version__ = "0.1.0"
