"""Where a server listens decides who can reach it: the one rule both network faces (the web
console, `serve`, and the policy router, `route`) apply before they bind. Standard library
only, so either face can ask without importing the other."""

from __future__ import annotations

import ipaddress
import secrets


def is_loopback(host: str) -> bool:
    """Only a loopback address (or `localhost`) is reachable from this machine alone; any
    other bind (a LAN address, 0.0.0.0, ::, a host name) is served to the network, which
    must then present a token."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip().strip("[]")).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A random access token (URL-safe, 32 characters)."""
    return secrets.token_urlsafe(24)
