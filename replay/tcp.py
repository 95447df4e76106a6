"""The plant over TCP: a server running the simulated robots, and their clients.

:func:`serve` listens (loopback only unless ``allow_remote``), serves one client at a time
(TCP_NODELAY) speaking :mod:`gonioflow.replay.protocol`, and builds the plant the HELLO names
from the whole plant it carries: a :class:`~gonioflow.replay.plant.SimPlant` for the Nukawa
robot, a :class:`~gonioflow.sim.fivebar_plant.FiveBarPlant` for the five-bar device (a
singularity, or an initial state it cannot take, ends the session with ``ERROR plant``).
No client can hold it: the HELLO's bounds cap the work of one TORQUE, the HELLO and every
later frame must arrive whole by a deadline (bytes that trickle in do not extend it), a
second client is refused ``busy`` at once, a torque beyond the motor limit and a state that
turns non-finite end the session with an ``ERROR``. Each session's end is logged with its
reason (:class:`SessionEnd`); the server keeps serving.

:class:`TcpPlant` is the client: a plant with the same ``reset``/``advance`` interface, so
:func:`~gonioflow.replay.loop.replay` runs unchanged against a plant in another process;
:class:`TcpFiveBarPlant` likewise has ``FiveBarPlant``'s ``start``/``step``.
``reset`` opens a session (connect, HELLO, HELLO_OK), ``advance`` is one TORQUE/STATE round
trip, ``close`` says BYE.

A tick costs each side one ``send`` and (a frame arriving whole) one ``recv_into``: the
frame is packed into a buffer made once (:func:`~gonioflow.replay.protocol.pack_torque_into`,
:func:`~gonioflow.replay.protocol.pack_state_into`), read into another
(:class:`FrameReader`) and its numbers taken from there
(:func:`~gonioflow.replay.protocol.tick_values`); the sockets are blocking with the kernel's
own timeouts (:func:`kernel_timeouts`), so no poll precedes a call; the server steps the
Nukawa plant with the compiled Runge-Kutta kernel. The bytes on the wire are the protocol's,
unchanged. Every failure is a :class:`PlantConnectionError` with one clear
line (nobody listening, no answer within ``timeout_s``, the peer's ERROR, a protocol breach,
another protocol version) and a :attr:`~PlantConnectionError.reason`; a replay that loses
its plant mid-run keeps what it has (:mod:`gonioflow.replay.abort`).

Examples
--------
>>> import threading
>>> from gonioflow.replay.plant import SimPlant
>>> from gonioflow.sim.model import NukawaModel
>>> stop, ready = threading.Event(), []
>>> th = threading.Thread(target=serve, kwargs=dict(ready=ready.append, stop=stop))
>>> th.start()                                                    # doctest: +SKIP
>>> with TcpPlant(*ready[0], timeout_s=5) as plant:               # doctest: +SKIP
...     q, dq = plant.reset((0, 0, 1.57), (0, 0, 0))
...     q, dq = plant.advance((0, 0, 0), 0.02)
>>> stop.set(); th.join()                                          # doctest: +SKIP
"""

from __future__ import annotations

import ipaddress
import logging
import math
import select
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gonioflow.errors import GonioflowError
from gonioflow.replay import protocol as proto
from gonioflow.replay.abort import CONNECTION_LOST, NO_ANSWER, PROTOCOL_ERROR
from gonioflow.replay.plant import SimPlant, State
from gonioflow.robot import ROBOT_TS_S

if TYPE_CHECKING:
    from gonioflow.sim.model import NukawaModel

__all__ = ["END_BYE", "END_CLIENT_ERROR", "END_FRAME_DEADLINE", "END_HANDSHAKE_DEADLINE",
           "END_INTERNAL", "END_LEFT", "END_MODEL", "END_PLANT", "END_PROTOCOL",
           "END_STOPPING", "END_TORQUE", "HANDSHAKE_TIMEOUT_S", "IDLE_TIMEOUT_S", "POLL_S",
           "RECV_BUFFER_BYTES", "TS_TOLERANCE", "FrameReader", "PlantConnectionError",
           "SessionEnd", "TcpFiveBarPlant", "TcpPlant", "fivebar_model_from_params",
           "is_loopback", "kernel_timeouts", "read_frame", "serve"]

log = logging.getLogger(__name__)

TS_TOLERANCE = 1e-9  # relative: a TORQUE's dt may differ from the HELLO's Ts by this


class PlantConnectionError(GonioflowError, ConnectionError):
    """The plant server cannot be reached, did not answer in time, or broke the protocol.

    :attr:`reason` is one of :data:`gonioflow.replay.abort.REASONS` (``"connection lost"``,
    ``"no answer"``, ``"protocol error"``): what a replay that loses its plant records.
    """

    def __init__(self, message: str, reason: str = CONNECTION_LOST) -> None:
        super().__init__(message)
        self.reason = reason


def is_loopback(host: str) -> bool:
    """Whether ``host`` names the loopback interface (``localhost``, 127.x.x.x, ``::1``).

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("localhost"), is_loopback("0.0.0.0")
    (True, True, False)
    """
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise EOFError(f"the peer closed the connection ({len(buf)} of {n} bytes read)")
        buf += chunk
    return bytes(buf)


def read_frame(sock: socket.socket, **checks) -> proto.Frame:
    """Read one frame from ``sock`` and unpack it (``checks``: ``expect``, ``tick``).

    Raises :class:`EOFError` if the peer closes, :class:`socket.timeout` on the socket's
    timeout, :class:`~gonioflow.replay.protocol.ProtocolError` on a bad frame (an oversized
    length prefix is refused before its body is read).

    Examples
    --------
    >>> a, b = socket.socketpair()
    >>> a.sendall(proto.pack_bye())
    >>> read_frame(b, expect=proto.BYE).name
    'BYE'
    >>> a.close(); b.close()
    """
    head = _recv_exact(sock, proto.LENGTH.size)
    n = proto.frame_length(head)
    return proto.unpack_frame(head + _recv_exact(sock, n), **checks)


#: The bytes a :class:`FrameReader` holds: one recv takes whatever has arrived, up to this.
RECV_BUFFER_BYTES = 4096


class FrameReader:
    """Whole frames from one socket, read into one buffer allocated once and reused.

    :meth:`fill` is one ``recv_into`` after what the buffer holds (into :attr:`buffer`
    itself when it holds nothing, as between ticks: no new object); :meth:`next` gives the
    offset and length of the next whole frame in :attr:`buffer`, or None while it is not all
    in. A frame split over many TCP segments is put together; frames that arrive together are
    given one by one; a length prefix no frame can have is refused
    (:class:`~gonioflow.replay.protocol.ProtocolError`) as soon as its 4 bytes are in,
    before any of its body is waited for. A frame stays in :attr:`buffer` until the next
    :meth:`fill`.

    Examples
    --------
    >>> a, b = socket.socketpair()
    >>> a.sendall(proto.pack_bye(1) + proto.pack_bye(2)[:5])
    >>> r = FrameReader(b)
    >>> r.fill(), r.next(), r.next()
    (21, (0, 12), None)
    >>> a.sendall(proto.pack_bye(2)[5:])
    >>> r.fill(), r.next(), proto.unpack_frame(r.frame_bytes(16, 12)).tick
    (11, (16, 12), 2)
    >>> a.close(); b.close()
    """

    def __init__(self, sock: socket.socket | None = None,
                 size: int = RECV_BUFFER_BYTES) -> None:
        if size < proto.MAX_FRAME_BYTES:
            raise ValueError(f"a frame reader needs at least {proto.MAX_FRAME_BYTES} bytes")
        self.buffer = bytearray(size)
        self.view = memoryview(self.buffer)
        self.attach(sock)

    def attach(self, sock: socket.socket | None) -> None:
        """Read from ``sock`` from now on, the buffer emptied (a new connection)."""
        self.sock = sock
        self.start = self.end = 0

    def next(self) -> tuple[int, int] | None:
        """``(offset, n)`` of the next whole frame in :attr:`buffer` (``n`` after the prefix).

        None if it is not all in yet; :class:`~gonioflow.replay.protocol.ProtocolError` if
        its length prefix is out of bounds.
        """
        at = self.start
        have = self.end - at
        if have < 4:
            return None
        n = proto.frame_length_from(self.buffer, at)
        if have < 4 + n:
            return None
        self.start = at + 4 + n
        return at, n

    def fill(self) -> int:
        """One ``recv_into``: the bytes read; :class:`EOFError` if the peer has closed.

        Whatever the socket's ``recv_into`` raises (a timeout) goes through.
        """
        start, end = self.start, self.end
        if start == end:  # nothing kept: read into the buffer itself, from its start
            self.start = self.end = end = 0
            got = self.sock.recv_into(self.buffer)
        else:
            if len(self.buffer) - end < proto.MAX_FRAME_BYTES:  # make room: the rest to the front
                rest = bytes(self.view[start:end])
                end = len(rest)
                self.buffer[:end] = rest
                self.start, self.end = 0, end
            got = self.sock.recv_into(self.view[end:])
        if not got:
            raise EOFError(f"the peer closed the connection ({self.end - self.start} bytes of a "
                           "frame read)")
        self.end = end + got
        return got

    def frame_bytes(self, at: int, n: int) -> bytes:
        """The frame at ``at`` (from :meth:`next`) as bytes, to unpack it whole."""
        return bytes(self.view[at:at + 4 + n])


def kernel_timeouts(sock: socket.socket, recv_s: float, send_s: float) -> bool:
    """Make ``sock`` blocking with the kernel's own receive and send timeouts, if it has them.

    Then each ``recv_into`` and ``send`` is one system call that waits at most ``recv_s`` or
    ``send_s`` and raises :class:`BlockingIOError` when that passes (a socket with a Python
    timeout polls before every call instead: two system calls). False, and ``sock`` left as
    it was, where the kernel's timeouts are not used (Windows).

    Examples
    --------
    >>> a, b = socket.socketpair()
    >>> ok = kernel_timeouts(b, 0.01, 1.0)
    >>> try:
    ...     b.recv(1)
    ... except BlockingIOError:
    ...     print("nothing within 0.01 s")
    nothing within 0.01 s
    >>> a.close(); b.close()
    """
    if sys.platform == "win32":  # pragma: no cover (its option takes milliseconds, not a timeval)
        return False
    try:
        for option, value in ((socket.SO_RCVTIMEO, recv_s), (socket.SO_SNDTIMEO, send_s)):
            whole, micro = divmod(max(round(value * 1e6), 1), 1_000_000)  # 0 0: forever
            sock.setsockopt(socket.SOL_SOCKET, option, struct.pack("@ll", whole, micro))
    except (OSError, OverflowError, struct.error):  # pragma: no cover
        return False
    sock.settimeout(None)
    return True


HANDSHAKE_TIMEOUT_S = 5.0  # from accept to a complete HELLO
IDLE_TIMEOUT_S = 30.0  # from each answer to the next complete frame
POLL_S = 0.05  # the server looks at the listening socket and ``stop`` this often at least

#: Why a session ended (:attr:`SessionEnd.reason`).
END_BYE = "bye"
END_LEFT = "client left"
END_HANDSHAKE_DEADLINE = "handshake deadline"
END_FRAME_DEADLINE = "frame deadline"
END_PROTOCOL = "protocol error"
END_MODEL = "plant refused"
END_TORQUE = "torque refused"
END_PLANT = "plant not finite"
END_CLIENT_ERROR = "client sent ERROR"
END_STOPPING = "server stopping"
END_INTERNAL = "internal error"


@dataclass(frozen=True)
class SessionEnd:
    """How one client's session ended: who, why (``END_*``), what was said, ticks served."""

    peer: str
    reason: str
    message: str
    ticks: int
    hello: bool  # whether the client sent a HELLO (sessions counted by max_sessions)

    def __str__(self) -> str:
        return (f"plant session with {self.peer} ended: {self.reason} after {self.ticks} "
                f"ticks" + (f" ({self.message})" if self.message else ""))


class _DeadlineError(Exception):
    """A frame did not arrive complete by its deadline."""


class _StoppingError(Exception):
    """The server was told to stop."""


def serve(host: str = "127.0.0.1", port: int = 0, *, max_sessions: int | None = None,
          ready: Callable[[tuple[str, int]], object] | None = None,
          stop: threading.Event | None = None, allow_remote: bool = False,
          idle_timeout_s: float = IDLE_TIMEOUT_S,
          handshake_timeout_s: float = HANDSHAKE_TIMEOUT_S,
          on_session_end: Callable[[SessionEnd], object] | None = None,
          clock: Callable[[], float] = time.monotonic,
          devices: tuple[str, ...] | None = None) -> int:
    """Serve the simulated plant over TCP, one client at a time, until told to stop.

    No client can hold the server: a HELLO out of the protocol's bounds
    (:func:`~gonioflow.replay.protocol.check_hello`) is refused, so one TORQUE is bounded
    work; the HELLO must be complete within ``handshake_timeout_s`` of the connection, and
    every later frame within ``idle_timeout_s`` of the server's last answer (whole frames:
    bytes that trickle in do not extend it); another client that connects meanwhile is
    refused ``busy`` at once; a torque beyond the HELLO's motor limit is refused
    (``ERROR torque``); a state that turns non-finite ends the session (``ERROR plant``).
    Every session's end is logged (``gonioflow.replay.tcp``) with its reason, and given to
    ``on_session_end``.

    Parameters
    ----------
    host, port : str, int
        Where to listen; port 0 picks a free one. A host that is not loopback is refused
        unless ``allow_remote``.
    max_sessions : int, optional
        Return after this many sessions (a client that sent a HELLO); None: serve forever.
    ready : callable, optional
        Called once with the ``(host, port)`` actually listened on.
    stop : threading.Event, optional
        Set it to make the server return (checked at least every 0.05 s).
    allow_remote : bool
        Allow a non-loopback ``host``.
    idle_timeout_s : float
        The deadline for each complete frame after the server's last answer, s.
    handshake_timeout_s : float
        The deadline for the complete HELLO after the connection, s.
    on_session_end : callable, optional
        Called with a :class:`SessionEnd` when each session ends.
    clock : callable
        The deadlines' clock, s (default ``time.monotonic``).
    devices : tuple of str, optional
        The devices served (``"nukawa"``, ``"fivebar"``); a HELLO for another is refused
        (``ERROR model``). Default both: each HELLO says which device to build.

    Returns
    -------
    int
        Sessions served.

    Examples
    --------
    >>> serve("0.0.0.0")
    Traceback (most recent call last):
    ...
    ValueError: refusing to listen on 0.0.0.0: not a loopback address (allow_remote=True to allow)
    """
    if not allow_remote and not is_loopback(host):
        raise ValueError(f"refusing to listen on {host}: not a loopback address "
                         "(allow_remote=True to allow)")
    served = tuple(proto.DEVICE_NAMES.values()) if devices is None else tuple(devices)
    unknown = sorted(set(served) - set(proto.DEVICE_NAMES.values()))
    if unknown or not served:
        raise ValueError(f"devices must be some of {sorted(proto.DEVICE_NAMES.values())}, "
                         f"got {list(served)}")
    for name, value in (("idle_timeout_s", idle_timeout_s),
                        ("handshake_timeout_s", handshake_timeout_s)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0 s, got {value!r}")
    if "nukawa" in served:  # its compiled step loaded (or compiled) before anyone connects
        _ServedNukawa.warm_up()
    if "fivebar" in served:
        from gonioflow.sim.fivebar_plant import FiveBarPlant

        FiveBarPlant.warm_up()
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as lsock:
        lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        lsock.bind((host, port))
        lsock.listen(4)
        where = lsock.getsockname()[:2]
        log.info("plant server listening on %s:%d", *where)
        if ready is not None:
            ready(where)
        sessions = 0
        while max_sessions is None or sessions < max_sessions:
            if stop is not None and stop.is_set():
                break
            readable, _, _ = select.select([lsock], [], [], POLL_S)
            if not readable:
                continue
            conn, peer = lsock.accept()
            with conn:
                link = _Link(conn, lsock, stop, clock, idle_timeout_s,
                             min(POLL_S, idle_timeout_s, handshake_timeout_s))
                end = _session(link, _peer(peer), idle_timeout_s, handshake_timeout_s,
                               served)
            log.log(logging.INFO if end.reason == END_BYE else logging.WARNING, "%s", end)
            if on_session_end is not None:
                on_session_end(end)
            if end.hello:
                sessions += 1
        return sessions


def _peer(addr) -> str:
    host, port = addr[:2]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


class _Link:
    """A session's connection: whole frames by a deadline, other clients refused meanwhile.

    One buffer each way for the whole session (:class:`FrameReader` in, :attr:`out` for the
    STATE frames). Between ticks the next frame is waited for by one blocking ``recv_into``
    that the kernel ends after ``wait_s`` (at most :data:`POLL_S` and either deadline):
    with a client that answers at once a tick is one ``recv_into`` and one ``send``. Only
    when nothing whole has come by then does it fall back to ``select`` on the connection
    and the listening socket until the deadline (a client that connects meanwhile is refused
    at once, ``stop`` is seen). Waiting clients are also refused every :data:`POLL_S` while
    a session runs fast.
    """

    def __init__(self, conn, lsock, stop, clock, send_timeout_s: float, wait_s: float) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # a client that does not read cannot block a send: the send times out
        self.blocking = kernel_timeouts(conn, wait_s, send_timeout_s)
        if not self.blocking:  # pragma: no cover (no kernel timeouts: a Python timeout)
            conn.settimeout(send_timeout_s)
        self.conn, self.lsock, self.stop, self.clock = conn, lsock, stop, clock
        self.frames = FrameReader(conn)
        self.out = bytearray(proto.STATE_FRAME.size)
        self.next_busy = -math.inf  # when to look at the listening socket next

    def _gone(self) -> bool:
        """Whether this session's client has closed (a FIN waiting to be read)."""
        if not select.select([self.conn], [], [], 0)[0]:
            return False
        try:
            return self.conn.recv(1, socket.MSG_PEEK) == b""
        except OSError:
            return True

    def busy(self) -> None:
        """Refuse every client waiting on the listening socket (ERROR busy), at once.

        Unless this session's client has already left: the next one is then served.
        """
        while select.select([self.lsock], [], [], 0)[0] and not self._gone():
            other, addr = self.lsock.accept()
            with other:
                other.settimeout(1.0)
                _refuse(other, proto.E_BUSY, "the plant server is busy with another client; "
                        "try again later")
            log.info("plant client %s refused: busy", _peer(addr))

    def frame(self, timeout_s: float) -> tuple[int, int]:
        """The next whole frame, ``(offset, n)`` in :attr:`frames`; by ``timeout_s`` from now.

        :class:`_DeadlineError` if it is not complete by then, :class:`_StoppingError` if
        the server is told to stop meanwhile.
        """
        if self.stop is not None and self.stop.is_set():
            raise _StoppingError
        now = self.clock()
        deadline = now + timeout_s
        if now >= self.next_busy:
            self.next_busy = now + POLL_S
            self.busy()
        frames = self.frames
        got = frames.next()
        if got is not None:
            return got
        if self.blocking:
            try:
                frames.fill()  # the kernel ends the wait after wait_s
            except (BlockingIOError, TimeoutError):
                pass
            else:
                got = frames.next()
                if got is not None:
                    return got
        while True:
            if self.stop is not None and self.stop.is_set():
                raise _StoppingError
            left = deadline - self.clock()
            if left <= 0:
                raise _DeadlineError
            readable, _, _ = select.select([self.conn, self.lsock], [], [], min(left, POLL_S))
            if self.conn in readable:  # first: a client that left frees the server for the next
                try:
                    frames.fill()
                except (BlockingIOError, TimeoutError):  # readable, then nothing after all
                    pass
                got = frames.next()
            if self.lsock in readable:
                self.busy()
            if got is not None:
                return got

    def read_frame(self, timeout_s: float, **checks) -> proto.Frame:
        """The next whole frame, unpacked and checked (``checks``: ``expect``, ``tick``)."""
        at, n = self.frame(timeout_s)
        return proto.unpack_frame(self.frames.frame_bytes(at, n), **checks)

    def send(self, data) -> None:
        """Send a frame, one ``send`` (within the send timeout: else :class:`TimeoutError`)."""
        try:
            self.conn.sendall(data)
        except BlockingIOError:  # the kernel's send timeout: the client does not read
            raise TimeoutError from None


def _refuse(conn: socket.socket, code: int, reason: str, tick: int = 0) -> None:
    try:
        conn.sendall(proto.pack_error(code, reason, tick))
    except OSError:
        pass


def _session(link: _Link, peer: str, idle_timeout_s: float, handshake_timeout_s: float,
             devices: tuple[str, ...] = tuple(proto.DEVICE_NAMES.values())) -> SessionEnd:
    """One client's session, to its end (whatever the client does)."""
    hello_seen = False
    tick = 0

    def end(reason: str, message: str = "", code: int | None = None) -> SessionEnd:
        if code is not None:
            _refuse(link.conn, code, message, tick)
        return SessionEnd(peer, reason, message, tick, hello_seen)

    try:
        f = link.read_frame(handshake_timeout_s, expect=proto.HELLO, tick=0)
        if f.type == proto.ERROR:
            return end(END_CLIENT_ERROR, f"{proto.ERROR_NAMES.get(f.code, f.code)}: {f.reason}")
        hello_seen = True
        if f.hello.device not in devices:
            return end(END_MODEL, f"this plant server serves the {' and '.join(devices)} "
                       f"device only, not {f.hello.device}", proto.E_MODEL)
        try:
            plant, ts, n = _build(f.hello)
        except ValueError as exc:
            return end(END_MODEL, str(exc), proto.E_MODEL)
        try:
            q, dq = plant.reset(f.hello.q0, f.hello.dq0)
        except _PlantStateError as exc:
            return end(END_PLANT, str(exc), proto.E_PLANT)
        l1, l2, l3 = plant.torque_limits_nm
        link.send(proto.pack_hello_ok(n, q, dq, 0.0))
        t = 0.0
        frames, out, advance = link.frames, link.out, plant.advance_floats
        while True:  # one tick: a TORQUE in, a STATE out, through the session's two buffers
            try:
                at, size = link.frame(idle_timeout_s)
            except _DeadlineError:
                return end(END_FRAME_DEADLINE, f"no complete frame within {idle_timeout_s:g} "
                           f"s after tick {tick}", proto.E_DEADLINE)
            v = proto.tick_values(frames.buffer, at, size, proto.TORQUE)
            if v is not None:
                k, t1, t2, t3, dt = v[4], v[5], v[6], v[7], v[8]
            else:  # not a plain TORQUE: BYE, ERROR, or refused with its reason
                f = proto.unpack_frame(frames.frame_bytes(at, size),
                                       expect=(proto.TORQUE, proto.BYE))
                if f.type == proto.BYE:
                    link.send(proto.pack_bye(tick))
                    return end(END_BYE)
                if f.type == proto.ERROR:
                    return end(END_CLIENT_ERROR,
                               f"{proto.ERROR_NAMES.get(f.code, f.code)}: {f.reason}")
                k, (t1, t2, t3), dt = f.tick, f.tau, f.dt_s
            if k != tick + 1:
                raise proto.ProtocolError(f"TORQUE for tick {k}, expected tick {tick + 1}",
                                          proto.E_TICK)
            if dt != ts and not math.isclose(dt, ts, rel_tol=TS_TOLERANCE, abs_tol=0.0):
                raise proto.ProtocolError(f"TORQUE dt {dt!r} s is not the HELLO's Ts "
                                          f"{ts!r} s")
            if abs(t1) > l1 or abs(t2) > l2 or abs(t3) > l3:
                j = 0 if abs(t1) > l1 else 1 if abs(t2) > l2 else 2
                v, lim = (t1, t2, t3)[j], (l1, l2, l3)[j]
                return end(END_TORQUE, f"TORQUE tick {k}: tau{j + 1} = {v:g} N m "
                           f"beyond the motor limit {lim:g} N m", proto.E_TORQUE)
            tick = k
            try:
                s = advance(t1, t2, t3, dt)
            except _PlantStateError as exc:
                return end(END_PLANT, f"tick {tick}: {exc}", proto.E_PLANT)
            except (ArithmeticError, ValueError):
                s = (math.nan,)
            x = sum(s)
            if x - x != 0.0 and not all(math.isfinite(v) for v in s):
                return end(END_PLANT, f"the plant's state is not finite after tick {tick} "
                           "(the integration diverged)", proto.E_PLANT)
            t += dt
            proto.pack_state_into(out, tick, t, s[:3], s[3:])
            link.send(out)
    except _DeadlineError:
        return end(END_HANDSHAKE_DEADLINE, f"no complete HELLO within "
                   f"{handshake_timeout_s:g} s of connecting", proto.E_DEADLINE)
    except _StoppingError:
        return end(END_STOPPING, "the plant server is stopping", proto.E_INTERNAL)
    except proto.ProtocolError as exc:
        if exc.code == proto.E_MODEL:  # a HELLO, out of bounds: a session all the same
            hello_seen = True
            return end(END_MODEL, str(exc), exc.code)
        return end(END_PROTOCOL, str(exc), exc.code)
    except (EOFError, ConnectionError) as exc:
        return end(END_LEFT, str(exc))
    except TimeoutError:
        return end(END_FRAME_DEADLINE, f"the client did not take the server's answer "
                   f"within {idle_timeout_s:g} s")
    except Exception as exc:  # the server must survive anything a session does
        log.exception("plant session with %s failed", peer)
        return end(END_INTERNAL, f"{type(exc).__name__}: {exc}", proto.E_INTERNAL)


class _PlantStateError(Exception):
    """The served plant cannot take (or reached) this state: a singularity, out of reach."""


class _ServedNukawa:
    """The Nukawa robot as the server holds it: a :class:`SimPlant`, stepped compiled.

    Each tick is :func:`gonioflow.sim.jit.advance`, the plant's Runge-Kutta step compiled
    (bit for bit :meth:`SimPlant.advance_floats`, the same steps per tick), on the state
    kept here; the session has already refused a torque that is not finite.
    """

    def __init__(self, plant: SimPlant) -> None:
        from gonioflow.sim import jit

        self.plant = plant
        self.torque_limits_nm = plant.model.torque_limits_nm
        self._constants = np.array(plant.model.kernel_constants)
        self._step = jit.advance
        self._s = (0.0,) * 6

    @staticmethod
    def warm_up() -> None:
        """Load the compiled step from numba's cache (compile it the first time, ~1 s)."""
        from gonioflow.sim import jit
        from gonioflow.sim.model import NukawaModel

        jit.advance(np.array(NukawaModel.table1().kernel_constants), *(0.0,) * 9, 0.005, 1)

    def reset(self, q0, dq0):
        q, dq = self.plant.reset(q0, dq0)
        self._s = (*q, *dq)
        return q, dq

    def advance_floats(self, t1, t2, t3, dt_s):
        n = self.plant.substeps(dt_s)
        q1, q2, q3, d1, d2, d3 = self._s
        self._s = s = self._step(self._constants, q1, q2, q3, d1, d2, d3, t1, t2, t3, dt_s / n, n)
        return s


class _ServedFiveBar:
    """The five-bar device as the server holds it: one ``FiveBarPlant`` per session.

    Its third joint does not exist: the torque limit there is 0 (a TORQUE's ``tau3`` must be
    0) and the state's third entries are 0.
    """

    def __init__(self, model, ts_s: float, substeps: int) -> None:
        self.model, self.ts_s, self.n = model, ts_s, substeps
        self.torque_limits_nm = (*model.torque_limits_nm, 0.0)
        self.plant = None

    def reset(self, q0, dq0):
        from gonioflow.sim.fivebar_plant import FiveBarPlant

        try:
            self.plant = FiveBarPlant(self.model, q0[:2], dq0[:2], ts_s=self.ts_s,
                                      substeps=self.n)
        except ValueError as exc:
            raise _PlantStateError(f"the device cannot start from q0 {list(q0[:2])} rad: "
                                   f"{exc}") from None
        s = self.plant.state
        return (float(s[0]), float(s[1]), 0.0), (float(s[2]), float(s[3]), 0.0)

    def advance_floats(self, t1, t2, t3, dt_s):
        try:
            s = self.plant.step((t1, t2))
        except ValueError as exc:  # a singularity within the period (SimInputError)
            raise _PlantStateError(str(exc)) from None
        return (float(s[0]), float(s[1]), 0.0, float(s[2]), float(s[3]), 0.0)


def _build(hello: proto.Hello):
    """The HELLO's plant, its Ts and steps per tick; ValueError if it cannot be built."""
    if hello.device == "fivebar":
        return _build_fivebar(hello)
    from gonioflow.sim.model import NukawaModel

    model = NukawaModel(**hello.params, source="the client's HELLO")
    plant = SimPlant(model, substeps=hello.substeps or None)
    n = plant.substeps(hello.ts_s)  # refuses a step count that is numerically unstable
    if n > proto.MAX_SUBSTEPS:
        raise ValueError(f"this plant needs {n} Runge-Kutta steps per {hello.ts_s:g} s tick, "
                         f"more than the server's {proto.MAX_SUBSTEPS}")
    return _ServedNukawa(plant), hello.ts_s, n


def fivebar_model_from_params(params: dict):
    """The ``FiveBarModel`` a five-bar HELLO's parameters describe (ValueError if none).

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> m = FiveBarModel.table2(0.458, 0.386, 70.0)
    >>> fivebar_model_from_params(proto.fivebar_params(m))._P == m._P
    True
    """
    from gonioflow.sim.fivebar_model import FiveBarModel
    from gonioflow.trajectories import fivebar as fb

    p = params
    geo = fb.Geometry(*p["lengths_m"], p["x_m"], p["mode_chain1"], p["mode_chain2"],
                      *p["subject_lengths_m"], p["min_heel_y_m"])
    return FiveBarModel(geo, p["link_masses_kg"], p["link_centroids_m"],
                        p["link_inertias_kgm2"], p["segment_masses_kg"],
                        p["segment_centroids_m"], p["segment_inertias_kgm2"], p["g"],
                        p["friction_nms_rad"], p["torque_limits_nm"], branch=p["branch"],
                        min_singular_deg=p["min_singular_deg"], source="the client's HELLO")


def _build_fivebar(hello: proto.Hello):
    from gonioflow.sim.fivebar_plant import DEFAULT_SUBSTEPS

    model = fivebar_model_from_params(hello.params)
    n = hello.substeps or DEFAULT_SUBSTEPS
    return _ServedFiveBar(model, hello.ts_s, n), hello.ts_s, n


class TcpPlant:
    """A plant in another process, reached over TCP (client side of the protocol).

    Parameters
    ----------
    host, port : str, int
        The plant server (``gonioflow plant serve``).
    model : NukawaModel, optional
        The plant the server builds, sent whole in the HELLO (lengths, masses, friction,
        motor limits, g); default Table 1's. The replay's in-process plant would be
        ``SimPlant(model, substeps=substeps)``: over TCP the states are the same to the bit.
    ts_s : float
        The controller's period, s (each ``advance`` must use it).
    substeps : int, optional
        Runge-Kutta steps per tick; default the in-process plant's
        (:func:`~gonioflow.sim.integrate.substeps_for`), sent in the HELLO.
    timeout_s : float
        Connect and read timeout, s.

    Raises
    ------
    ValueError
        A plant or period the protocol cannot carry (the bounds of
        :func:`~gonioflow.replay.protocol.check_hello`), or an unstable step count.

    Examples
    --------
    >>> plant = TcpPlant("127.0.0.1", 1, timeout_s=1)    # port 1: nobody listens
    >>> plant.reset((0, 0, 0), (0, 0, 0))
    Traceback (most recent call last):
    ...
    gonioflow.replay.tcp.PlantConnectionError: no plant server at tcp://127.0.0.1:1 ...
    """

    def __init__(self, host: str, port: int, model: NukawaModel | None = None, *,
                 ts_s: float = ROBOT_TS_S, substeps: int | None = None,
                 timeout_s: float = 5.0) -> None:
        from gonioflow.sim.model import NukawaModel

        model = NukawaModel.table1() if model is None else model
        self.host, self.port, self.timeout_s, self.ts_s = host, int(port), timeout_s, ts_s
        self.model = model
        n = SimPlant(model, substeps=substeps).substeps(ts_s)  # as the in-process plant
        self._setup(dict(device="nukawa", params=proto.nukawa_params(model), ts_s=ts_s,
                         substeps=n), "plant")

    def _setup(self, spec: dict, what: str) -> None:
        """The HELLO's fields (checked now), and the session's state and buffers, made once."""
        try:
            proto.pack_hello(**spec)
        except proto.ProtocolError as exc:
            raise ValueError(f"the plant server cannot take this {what}: {exc}") from None
        self._spec = spec
        self._sock: socket.socket | None = None
        self._tick = 0
        self._substeps: int | None = None
        self.round_trip_s: list[float] = []
        #: The buffers every tick reuses: the TORQUE frame is packed into :attr:`send_buffer`,
        #: the STATE read into :attr:`reader`'s (one of each per plant, for all its sessions).
        self.send_buffer = bytearray(proto.TORQUE_FRAME.size)
        self.reader = FrameReader()

    @property
    def address(self) -> str:
        """``tcp://HOST:PORT``."""
        return f"tcp://{self.host}:{self.port}"

    def __enter__(self) -> TcpPlant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def substeps(self, dt_s: float) -> int:
        """Runge-Kutta steps the server takes per tick (known after :meth:`reset`).

        Examples
        --------
        >>> TcpPlant("127.0.0.1", 1).substeps(0.02)
        Traceback (most recent call last):
        ...
        gonioflow.replay.tcp.PlantConnectionError: not connected: reset() opens the session
        """
        if self._substeps is None:
            raise PlantConnectionError("not connected: reset() opens the session")
        return self._substeps

    def _fail(self, what: str, reason: str) -> PlantConnectionError:
        self._drop()
        return PlantConnectionError(f"plant server at {self.address}: {what}", reason)

    def _next(self) -> tuple[int, int]:
        """The next whole frame from the server: ``(offset, n)`` in :attr:`reader`."""
        reader = self.reader
        try:
            got = reader.next()
            while got is None:
                reader.fill()  # one recv_into, within timeout_s (the kernel's timeout)
                got = reader.next()
        except (TimeoutError, BlockingIOError):
            raise self._fail(f"no answer within {self.timeout_s:g} s", NO_ANSWER) from None
        except EOFError:
            raise self._fail("closed the connection", CONNECTION_LOST) from None
        except OSError as exc:
            raise self._fail(f"connection lost ({exc.strerror or exc})",
                             CONNECTION_LOST) from None
        except proto.ProtocolError as exc:
            raise self._breach(exc) from None
        return got

    def _breach(self, exc: proto.ProtocolError) -> PlantConnectionError:
        if exc.code == proto.E_VERSION:
            return self._fail(f"speaks another protocol version ({exc}); this client "
                              f"speaks version {proto.VERSION}", PROTOCOL_ERROR)
        return self._fail(f"protocol error: {exc}", PROTOCOL_ERROR)

    def _read(self, **checks) -> proto.Frame:
        """The next frame, unpacked and checked; the server's ERROR is a failure."""
        return self._unpack(*self._next(), **checks)

    def _unpack(self, at: int, n: int, **checks) -> proto.Frame:
        """The frame at ``at`` in :attr:`reader`, unpacked and checked (ERROR: a failure)."""
        try:
            f = proto.unpack_frame(self.reader.frame_bytes(at, n), **checks)
        except proto.ProtocolError as exc:
            raise self._breach(exc) from None
        if f.type == proto.ERROR:
            raise self._fail(f"refused ({proto.ERROR_NAMES.get(f.code, f.code)}): {f.reason}",
                             PROTOCOL_ERROR)
        return f

    def _send(self, data) -> None:
        try:
            self._sock.sendall(data)
        except (TimeoutError, BlockingIOError):
            raise self._fail(f"could not send within {self.timeout_s:g} s", NO_ANSWER) from None
        except OSError as exc:
            raise self._fail(f"connection lost ({exc.strerror or exc})",
                             CONNECTION_LOST) from None

    def reset(self, q0, dq0) -> tuple[State, State]:
        """Open a session (connect, HELLO with ``q0, dq0``) and return the server's state.

        Examples
        --------
        >>> TcpPlant("127.0.0.1", 1, timeout_s=1).reset((0, 0, 0), (0, 0, 0))
        Traceback (most recent call last):
        ...
        gonioflow.replay.tcp.PlantConnectionError: no plant server at ... (connection refused)...
        """
        self.close()
        try:
            hello = proto.pack_hello(q0=q0, dq0=dq0, **self._spec)
        except proto.ProtocolError as exc:
            raise ValueError(f"the plant server cannot start from this state: {exc}") from None
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except ConnectionRefusedError:
            raise PlantConnectionError(f"no plant server at {self.address} (connection "
                                       "refused): start one with gonioflow plant serve") from None
        except TimeoutError:
            raise PlantConnectionError(f"plant server at {self.address}: no connection within "
                                       f"{self.timeout_s:g} s") from None
        except OSError as exc:
            raise PlantConnectionError(f"cannot connect to {self.address}: "
                                       f"{exc.strerror or exc}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        kernel_timeouts(sock, self.timeout_s, self.timeout_s)  # else the socket's own timeout
        self._sock, self._tick = sock, 0
        self.reader.attach(sock)
        self._send(hello)
        f = self._read(expect=proto.HELLO_OK, tick=0)
        self._substeps = f.substeps
        return f.q, f.dq

    def advance(self, tau, dt_s: float) -> tuple[State, State]:
        """One tick: send TORQUE (``tau`` N m held ``dt_s`` s), return the STATE answered.

        Examples
        --------
        >>> TcpPlant("127.0.0.1", 1).advance((0, 0, 0), 0.02)
        Traceback (most recent call last):
        ...
        gonioflow.replay.tcp.PlantConnectionError: not connected: reset() opens the session
        """
        if self._sock is None:
            raise PlantConnectionError("not connected: reset() opens the session")
        k = self._tick + 1
        t0 = time.perf_counter()
        out = self.send_buffer
        proto.pack_torque_into(out, k, tau, dt_s)  # a TORQUE frame is 48 bytes: all of out
        self._send(out)
        at, n = self._next()
        v = proto.tick_values(self.reader.buffer, at, n, proto.STATE, k)
        if v is None:  # not a plain STATE of tick k: the server's ERROR, or a breach
            f = self._unpack(at, n, expect=proto.STATE, tick=k)
            q, dq = f.q, f.dq
        else:
            q, dq = v[6:9], v[9:12]
        self.round_trip_s.append(time.perf_counter() - t0)
        self._tick = k
        return q, dq

    def _drop(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock, self._substeps = None, self._substeps

    def close(self) -> None:
        """End the session (BYE, wait briefly for the server's BYE); harmless if none.

        Examples
        --------
        >>> TcpPlant("127.0.0.1", 1).close()
        """
        if self._sock is None:
            return
        try:
            self._sock.sendall(proto.pack_bye(self._tick))
            self._sock.settimeout(min(self.timeout_s, 1.0))
            self._read(expect=proto.BYE)
        except (OSError, EOFError, proto.ProtocolError):
            pass
        finally:
            self._drop()


class TcpFiveBarPlant(TcpPlant):
    """The five-bar device in a plant server: the step interface of ``FiveBarPlant``.

    ``start(q0, dq0)`` opens the session (HELLO with the whole device,
    :func:`~gonioflow.replay.protocol.fivebar_params`) and returns the state ``(Q1, Q2, Q1',
    Q2')``; ``step(tau)`` is one TORQUE ``(tau1, tau2, 0)`` / STATE round trip. So
    :func:`~gonioflow.sim.fivebar_plant.replay_fivebar_stepped` runs the same control law
    against it as against an in-process ``FiveBarPlant``, and the states are the same to the
    bit. Failures are :class:`PlantConnectionError` (a singularity on the server's side is
    its ``ERROR plant``).

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> plant = TcpFiveBarPlant("127.0.0.1", 1, FiveBarModel.table2(0.458, 0.386, 70.0),
    ...                         timeout_s=1)
    >>> plant.start((2.0, 1.0), (0.0, 0.0))
    Traceback (most recent call last):
    ...
    gonioflow.replay.tcp.PlantConnectionError: no plant server at tcp://127.0.0.1:1 ...
    """

    def __init__(self, host: str, port: int, model, *, ts_s: float = ROBOT_TS_S,
                 substeps: int | None = None, timeout_s: float = 5.0) -> None:
        from gonioflow.sim.fivebar_plant import DEFAULT_SUBSTEPS

        self.host, self.port, self.timeout_s, self.ts_s = host, int(port), timeout_s, ts_s
        self.model = model
        n = DEFAULT_SUBSTEPS if substeps is None else int(substeps)
        self._setup(dict(device="fivebar", params=proto.fivebar_params(model), ts_s=ts_s,
                         substeps=n), "device")
        self.state = None

    def start(self, q0, dq0):
        """Open the session at ``q0, dq0`` (Q1, Q2 rad and rad/s); the state (4,)."""
        import numpy as np

        q0, dq0 = (tuple(float(v) for v in a) for a in (q0, dq0))
        q, dq = self.reset((*q0[:2], 0.0), (*dq0[:2], 0.0))
        self.state = np.array([q[0], q[1], dq[0], dq[1]])
        return self.state.copy()

    def step(self, tau):
        """Hold ``tau`` (Q1, Q2 N m) one period on the server; the state (4,)."""
        q, dq = self.advance([float(tau[0]), float(tau[1]), 0.0], self.ts_s)
        state = self.state  # made by start, refilled each tick
        state[0], state[1], state[2], state[3] = q[0], q[1], dq[0], dq[1]
        return state.copy()
