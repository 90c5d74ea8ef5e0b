"""evo0-eval: declarative, blinded, durable evaluation of robot policies."""

__version__ = "0.1.0"
