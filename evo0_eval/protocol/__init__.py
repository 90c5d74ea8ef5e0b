"""Protocol format: typed schema, YAML loader with includes and located errors."""

from evo0_eval.protocol.loader import LoadedProtocol, load_protocol

__all__ = ["LoadedProtocol", "load_protocol"]
