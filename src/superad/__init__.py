"""superad: SUPER-AD training, evaluation and sweeps composed from the superad-* packages."""

__version__ = "0.1.0"
