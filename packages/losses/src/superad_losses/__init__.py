"""SUPER-AD losses: MC-sampled perception loss, focal, dice, detection, Laplace NLL."""

__version__ = "0.1.0"
