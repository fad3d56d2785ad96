"""What the live view sends each frame: points as float16 offsets within their stated precision,
positions only for a new state, and a client that reads slowly gets the newest state, not a
backlog (frames do not queue on the server)."""

from __future__ import annotations

import base64
import os
import socket
import time

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from viser import _messages as vm

from previs.view.app import POINTS_REACH, AtomsNode, TrajectoryView, encode_points, quiet_server

PROTOCOL = f"viser-v{viser.__version__}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_float16_points_round_trip_within_an_eighth_of_a_radius():
    rng = np.random.default_rng(3)
    origin = np.array([1234.5, -87.25, 3.0])
    offsets = rng.uniform(-POINTS_REACH, POINTS_REACH, (200_000, 3)) * 0.999
    offsets[:1000] *= rng.uniform(0, 1e-3, (1000, 1))  # near the origin: finer steps
    p = origin + offsets
    enc = encode_points(p, origin)
    assert enc is not None and enc.dtype == np.float16 and enc.shape == p.shape
    err = np.abs(enc.astype(float) + origin - p)
    # a float16 rounds to within 2^-11 of its value (plus the float64 rounding of the offset)
    assert (err <= np.abs(offsets) * 2.0**-11 + 1e-9).all()
    assert err.max() <= 1 / 8
    assert err[:1000].max() < 1e-3  # the precision is relative: near the origin far finer


@pytest.mark.parametrize("bad", [POINTS_REACH, -POINTS_REACH * 3, np.inf, np.nan])
def test_float16_points_refuse_what_they_cannot_hold(bad):
    p = np.zeros((10, 3))
    p[7, 1] = bad
    assert encode_points(p, np.zeros(3)) is None


def test_points_follow_atoms_that_spread_beyond_float16s_reach():
    server = quiet_server("127.0.0.1", free_port())
    try:
        p = np.random.default_rng(0).uniform(-50, 50, (500, 3))
        node = AtomsNode(server, p, np.zeros((500, 3), np.uint8), sphere_limit=0)
        assert node.mode == "points" and node.precision == "float16"

        def drawn():
            h = node.handle
            return np.asarray(h.points, float) + np.asarray(h.position, float)

        shift = np.array([3.0, -2.0, 0.5])
        node.update(p + 700.0, shift=shift)  # moved beyond the reach of the first origin
        assert node.precision == "float16"
        assert np.abs(drawn() - (p + 700.0 - shift)).max() <= 1 / 8
        wide = p.copy()
        wide[0] = [5000.0, 0, 0]  # now spanning more than float16 can hold to 1/8: float32
        node.update(wide)
        assert node.precision == "float32" and node.handle.points.dtype == np.float32
        assert np.abs(drawn() - (wide - shift)).max() <= 1e-3
    finally:
        server.stop()


class Drift:
    """A recorded run of ``n`` atoms on a line, moving by 0.25 along x each frame."""

    def __init__(self, n: int, frames: int) -> None:
        self.base = np.stack([np.arange(n) % 400 * 1.0, np.arange(n) // 400 * 1.0, np.zeros(n)], 1)
        self.groups = np.zeros(n, np.int64)
        self.bonds = np.zeros((0, 2), np.int64)
        self.rounds = np.arange(frames) * 10

    def positions(self, i: int) -> np.ndarray:
        return self.base + [0.25 * i, 0.0, 0.0]


def atoms_updates(view) -> list:
    """The positions updates of the atoms waiting in the server's outgoing buffer."""
    buf = view.server._websock_server._broadcast_buffer
    with buf.buffer_lock:
        msgs = list(buf.message_from_id.values())
    return [
        m
        for m in msgs
        if isinstance(m, vm.SceneNodeUpdateMessage) and m.name == "/atoms" and "points" in m.updates
    ]


def received_points(data: bytes) -> list[np.ndarray]:
    """The atoms' positions updates in one websocket message of viser's wire format: a header of
    two lengths, zstd-compressed msgpack, then the raw binary buffers, each 8-byte aligned."""
    size, csize = int.from_bytes(data[:8], "little"), int.from_bytes(data[8:16], "little")
    body = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(data[16 : 16 + csize], size))
    offsets, at = [], 16 + csize
    for length in body.get("binaryBufferLengths", ()):
        at += (8 - at % 8) % 8
        offsets.append(at)
        at += length
    out = []
    for m in body["messages"]:
        if m.get("type") == "SceneNodeUpdateMessage" and m.get("name") == "/atoms":
            ph = m["updates"].get("points")
            if isinstance(ph, dict) and "__binary_index" in ph:
                i = ph["__binary_index"]
                raw = data[offsets[i] : offsets[i] + body["binaryBufferLengths"][i]]
                out.append(np.frombuffer(raw, np.dtype(ph["dtype"])).reshape(-1, 3).astype(float))
    return out


class SlowClient:
    """A websocket client that reads only when told to (websockets' own clients read in a thread
    of their own, taking everything in): the handshake by hand, then frames as they are asked for.
    Its receive window is small, as a page that falls behind keeps it."""

    def __init__(self, port: int, path: str) -> None:
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 64 * 1024)
        self.sock.settimeout(30)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                f"Sec-WebSocket-Protocol: {PROTOCOL}\r\n\r\n"
            ).encode()
        )
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self.buf += self.sock.recv(4096)
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        assert head.startswith(b"HTTP/1.1 101"), head

    def _take(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 20)
            assert chunk, "the server closed the connection"
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def recv(self) -> bytes:
        """The next binary message (control frames are passed over)."""
        data = b""
        while True:
            b0, b1 = self._take(2)
            n = b1 & 0x7F
            if n == 126:
                n = int.from_bytes(self._take(2), "big")
            elif n == 127:
                n = int.from_bytes(self._take(8), "big")
            payload = self._take(n)
            if b0 & 0x0F in (0x8, 0x9, 0xA):  # close, ping, pong
                continue
            data += payload
            if b0 & 0x80:
                return data

    def close(self) -> None:
        self.sock.close()


def test_a_client_that_does_not_read_gets_the_newest_state_not_a_backlog():
    n, frames = 200_000, 40  # 1.2 MB a state: more than the sockets between them hold many of
    traj = Drift(n, frames)
    view = TrajectoryView(traj, port=free_port(), follow=False, sphere_limit=0)  # frames pushed by hand
    view._playing = False
    client = SlowClient(view.server.get_port(), f"/?token={view.token}")
    try:
        live = view.server._websock_server._live_connections  # (a page joins get_clients() later)
        t0 = time.time()
        while not live and time.time() - t0 < 30:
            time.sleep(0.05)
        assert live
        for i in range(frames):  # the client reads nothing meanwhile
            view._frame = i
            view._push()
            assert len(atoms_updates(view)) <= 1, "positions queue up on the server"
        assert view.states_sent == frames
        got: list[np.ndarray] = []
        last = traj.positions(frames - 1) - view.atoms.origin
        t0 = time.time()
        while not (got and np.abs(got[-1] - last).max() <= 1 / 8) and time.time() - t0 < 60:
            got += received_points(client.recv())
        assert got and np.abs(got[-1] - last).max() <= 1 / 8, "the newest state never came"
        # the first states went out while the sockets had room; the rest were skipped
        assert len(got) <= frames // 4, f"{len(got)} of {frames} states queued for a client that did not read"
    finally:
        client.close()
        view.close()


def test_a_new_colour_alone_sends_no_positions():
    traj = Drift(1000, 3)
    view = TrajectoryView(traj, port=free_port(), sphere_limit=0)
    view._playing = False
    try:
        view._push()
        sent = view.states_sent, view.frames_sent
        view._push()  # nothing new: nothing sent
        assert (view.states_sent, view.frames_sent) == sent
        view._colour_seq += 1  # as a change of "Colour by" does
        view._push()
        assert view.states_sent == sent[0] and view.frames_sent == sent[1] + 1
        view._frame = 1
        view._push()
        assert view.states_sent == sent[0] + 1
    finally:
        view.close()
