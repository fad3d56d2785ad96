"""The live view obeys only its own page: a per-launch secret, an Origin check, bounded controls.

viser serves the page and its WebSocket on one port and checks neither who connects nor what
they send. :func:`protect` puts a gate in front of every WebSocket connection: the connection
must carry the launch's secret ``token`` (in the URL the view prints, as Jupyter does; the page
passes it on to its WebSocket) and, when the browser says where the page came from (``Origin``),
come from the view's own address. Any other connection is closed before a message of it is
read, and before the scene is sent to it; the simulation and the other viewers go on.

:func:`bounded` clamps a control value (rounds per frame, frames per second) to its range and
:func:`poke_target` checks a drag target: finite and within the world's reach; the views call
them on every message, so a forged message cannot stall or poison the simulation.
"""

from __future__ import annotations

import hmac
import math
import secrets
from urllib.parse import parse_qs, urlsplit

import numpy as np

__all__ = ["protect", "bounded", "poke_target", "REACH"]

# A poke target must lie within this distance of the atoms' bounding box (atom radii): a drag
# moves an atom by at most a few hundred radii; 1e300 or NaN would poison the world.
REACH = 1e4

CLOSE_POLICY = 1008  # WebSocket close code: policy violation


def _loopback(host: str | None) -> bool:
    return host in ("127.0.0.1", "localhost", "::1", "[::1]")


def origin_ok(origin: str | None, host_header: str | None) -> bool:
    """Whether a connection's ``Origin`` is the view's own page. No Origin (not a browser: a
    script that has the token) is let through; a browser always sends one."""
    if origin is None:
        return True
    o = urlsplit(origin)
    if o.scheme not in ("http", "https") or not o.hostname:
        return False
    if host_header and o.netloc.lower() == host_header.lower():
        return True  # the page was served from the address the socket was opened to
    h = urlsplit(f"//{host_header}") if host_header else None
    # 127.0.0.1 and localhost are the same machine; the port must still match
    return bool(h and _loopback(o.hostname) and _loopback(h.hostname) and o.port == h.port)


def protect(server) -> str:
    """Gate every WebSocket connection to viser ``server`` on a fresh secret; returns it.

    The check runs first among viser's connection callbacks, before any message is read from the
    client and before the scene is sent to it."""
    token = secrets.token_urlsafe(24)
    ws = server._websock_server  # viser.infra.WebsockServer: the one place connections arrive

    async def gate(client) -> None:
        conn = ws._live_connections.get(client.client_id)
        if conn is None or conn.request is None:
            return
        req = conn.request
        given = parse_qs(urlsplit(req.path).query).get("token", [""])[0]
        ok_token = hmac.compare_digest(given.encode(), token.encode())
        ok_origin = origin_ok(req.headers.get("Origin"), req.headers.get("Host"))
        if not (ok_token and ok_origin):
            why = "wrong or missing token" if not ok_token else "another page's origin"
            await conn.close(CLOSE_POLICY, f"previs view: refused ({why})")

    ws._client_connect_cb.insert(0, gate)
    return token


def bounded(value, least: float, most: float, default: float) -> float:
    """``value`` as a float within ``least..most``; ``default`` when it is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        return default
    if not math.isfinite(v):
        return default
    return min(max(v, least), most)


def poke_target(target, positions: np.ndarray) -> np.ndarray | None:
    """A drag target as a (3,) float array, or None when it is not three finite numbers within
    :data:`REACH` of the atoms (a forged or broken message: the drag is ignored)."""
    try:
        t = np.asarray(target, dtype=float).reshape(3)
    except (TypeError, ValueError):
        return None
    if not np.isfinite(t).all():
        return None
    lo, hi = positions.min(axis=0) - REACH, positions.max(axis=0) + REACH
    if (t < lo).any() or (t > hi).any():
        return None
    return t
