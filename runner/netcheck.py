"""Whether something answers at a TCP address: the up-front check of the services an option names (a Dask
scheduler at ``run --cluster``, a Rerun viewer at ``--rerun spawn / connect``), before any work starts."""

from __future__ import annotations

import socket


def tcp_answers(host: str, port: int, timeout_s: float) -> OSError | None:
    """None when a TCP connection to ``host:port`` opens within ``timeout_s``; else the error (a
    :class:`socket.gaierror` for a host that does not resolve)."""
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        return exc
    return None
