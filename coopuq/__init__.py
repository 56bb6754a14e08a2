"""coopuq: cooperative, uncertainty-aware multi-robot social navigation."""

__version__ = "0.1.0"
