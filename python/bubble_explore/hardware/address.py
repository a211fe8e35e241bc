"""Device addresses: always given by the user, never defaulted (PROTOCOLS.md)."""


def device_address(host: str, port: int, device: str) -> tuple[str, int]:
    """``(host, port)`` after checking both; ``device`` names what has no default address."""
    if not host:
        raise ValueError(f"host must be given (no default {device} address)")
    if not isinstance(port, int) or not 0 < port < 65536:
        raise ValueError(f"port must be 1..65535, got {port!r}")
    return (host, port)
