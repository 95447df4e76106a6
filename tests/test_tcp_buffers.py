"""The per-tick path of the TCP plant: frames packed into and read from buffers kept.

Both sides pack a tick's frame into a buffer made once and read frames into another with
``recv_into``, taking the frame's fields straight from it. Checked here against independent
sources: the bytes against the byte layout of docs/replay.md written out with ``struct``, the
fast reads against :func:`unpack_frame` (the reference), the states against an in-process
``SimPlant``. Frames split into single bytes by a real TCP client on 127.0.0.1, and frames
that arrive many at once, are read whole and in order; the buffers are the same objects
across ticks. No assertion depends on the wall clock (timeouts only bound a broken test).
"""

from __future__ import annotations

import math
import random
import socket
import struct
import threading
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_protocol_tcp import server

from gonioflow.replay import SimPlant
from gonioflow.replay import protocol as proto
from gonioflow.replay.tcp import FrameReader, TcpFiveBarPlant, TcpPlant, read_frame
from gonioflow.sim import NukawaModel
from gonioflow.sim.fivebar_model import FiveBarModel
from gonioflow.sim.fivebar_plant import FiveBarPlant

T1 = NukawaModel.table1()
TORQUE_LAYOUT = "<IBBHQ4d"  # docs/replay.md: u32 length, u8 type, u8 version, u16 0, u64 tick
STATE_LAYOUT = "<IBBHQ7d"


def documented_torque(tick, tau, dt) -> bytes:
    return struct.pack(TORQUE_LAYOUT, 44, 4, 2, 0, tick, *tau, dt)


def documented_state(tick, time_s, q, dq) -> bytes:
    return struct.pack(STATE_LAYOUT, 68, 5, 2, 0, tick, time_s, *q, *dq)


def random_floats(rng, n):
    return [rng.choice([rng.uniform(-400, 400), rng.uniform(-1e-300, 1e-300), -0.0,
                        rng.uniform(-1e300, 1e300)]) for _ in range(n)]


# ------------------------------------------------------------------ packing into a buffer


def test_frames_packed_into_a_buffer_are_the_documented_bytes():
    rng = random.Random(17)
    torque_buf, state_buf = bytearray(48), bytearray(72)
    for _ in range(300):
        tick = rng.choice([1, rng.randrange(2**64)])
        tau, (dt, *_) = random_floats(rng, 3), random_floats(rng, 1)
        assert proto.pack_torque_into(torque_buf, tick, tau, dt) == 48
        assert bytes(torque_buf) == documented_torque(tick, tau, dt)
        time_s, *s = random_floats(rng, 7)
        assert proto.pack_state_into(state_buf, tick, time_s, tuple(s[:3]), s[3:]) == 72
        assert bytes(state_buf) == documented_state(tick, time_s, s[:3], s[3:])


@pytest.mark.parametrize("tick, tau, dt", [
    (1, (1, 2, 3), 0.02),                                  # ints
    (1, np.array([1.5, -2.0, 0.25]), np.float64(0.02)),    # numpy numbers
    (1, [1e308, 1e308, 1e308], 0.02),                      # finite, but their sum is not
    (1, (True, 2.0, 3.0), 0.02),
])
def test_other_numbers_give_the_same_bytes_as_pack_torque(tick, tau, dt):
    buf = bytearray(48)
    assert proto.pack_torque_into(buf, tick, tau, dt) == 48
    assert bytes(buf) == proto.pack_torque(tick, tau, dt) == documented_torque(
        tick, [float(v) for v in tau], float(dt))


@pytest.mark.parametrize("tick, tau, dt", [
    (1, [math.nan, 0.0, 0.0], 0.02), (1, [0.0, math.inf, 0.0], 0.02),
    (1, [0.0, 0.0, 0.0], -math.inf), (1, [0.0, 0.0], 0.02), (1, [0.0] * 4, 0.02),
    (-1, [0.0] * 3, 0.02), (2**64, [0.0] * 3, 0.02), (True, [0.0] * 3, 0.02),
    (1.0, [0.0] * 3, 0.02), (1, ["a", 0.0, 0.0], 0.02),
])
def test_pack_torque_into_refuses_what_pack_torque_refuses(tick, tau, dt):
    with pytest.raises(proto.ProtocolError) as want:
        proto.pack_torque(tick, tau, dt)
    buf = bytearray(b"\x55" * 48)
    with pytest.raises(proto.ProtocolError) as got:
        proto.pack_torque_into(buf, tick, tau, dt)
    assert str(got.value) == str(want.value)
    assert buf == b"\x55" * 48  # nothing written


@pytest.mark.parametrize("q, dq, time_s", [
    ((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), 0.1), ((0.0, 0.0, 0.0), (0.0, 0.0, -math.inf), 0.1),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), math.nan), ((0.0, 0.0), (0.0, 0.0, 0.0), 0.1),
])
def test_pack_state_into_refuses_what_pack_state_refuses(q, dq, time_s):
    with pytest.raises(proto.ProtocolError) as want:
        proto.pack_state(1, time_s, q, dq)
    with pytest.raises(proto.ProtocolError) as got:
        proto.pack_state_into(bytearray(72), 1, time_s, q, dq)
    assert str(got.value) == str(want.value)


# ------------------------------------------------------------------ reading from a buffer


def _frames_to_read():
    """(frame bytes, type, tick asked): good ones and every way to break them."""
    good_t = documented_torque(5, (1.0, -2.0, 3.5), 0.02)
    good_s = documented_state(5, 0.1, (0.1, 0.2, 0.3), (-1.0, 0.0, 2.0))
    cases = [pytest.param(good_t, proto.TORQUE, None, id="torque"),
             pytest.param(good_t, proto.TORQUE, 5, id="torque-tick"),
             pytest.param(good_s, proto.STATE, 5, id="state-tick"),
             pytest.param(good_t, proto.TORQUE, 6, id="torque-other-tick"),
             pytest.param(good_s, proto.STATE, 4, id="state-other-tick"),
             pytest.param(good_t, proto.STATE, 5, id="torque-for-state"),
             pytest.param(good_s, proto.TORQUE, None, id="state-for-torque")]
    names = {1: "type", 2: "version", 3: "reserved", 5: "first-number", 6: "second-number",
             7: "third-number"}
    for good, ftype, kind in ((good_t, proto.TORQUE, "torque"), (good_s, proto.STATE, "state")):
        fmt = TORQUE_LAYOUT if ftype == proto.TORQUE else STATE_LAYOUT
        fields = list(struct.unpack(fmt, good))
        for i, value in [(2, 1), (2, 3), (3, 1), (1, 9), (5, math.nan), (6, math.inf),
                         (7, -math.inf), (6, 1e308)]:
            bad = list(fields)
            bad[i] = value
            cases.append(pytest.param(struct.pack(fmt, *bad), ftype, 5,
                                      id=f"{kind}-{names[i]}-{value}"))
        bad = list(fields)
        bad[5] = bad[6] = 1e308  # finite numbers whose sum is not
        cases.append(pytest.param(struct.pack(fmt, *bad), ftype, 5, id=f"{kind}-sum-overflows"))
    cases += [pytest.param(proto.pack_bye(5), proto.TORQUE, None, id="bye-for-torque"),
              pytest.param(proto.pack_bye(5), proto.STATE, 5, id="bye-for-state"),
              pytest.param(proto.pack_error(proto.E_PLANT, "diverged", 5), proto.STATE, 5,
                           id="error"),
              pytest.param(proto.pack_hello(), proto.TORQUE, None, id="hello-for-torque")]
    return cases


def assert_agrees(data: bytes, ftype: int, tick) -> None:
    """tick_values on ``data`` (inside a bigger buffer) says what unpack_frame says."""
    buf = bytearray(b"\xaa" * 7) + data + b"\xbb" * 5
    n = proto.frame_length_from(buf, 7)
    assert n == len(data) - 4
    got = proto.tick_values(buf, 7, n, ftype, tick)
    try:
        want = proto.unpack_frame(data, expect=ftype, tick=tick)
    except proto.ProtocolError:
        want = None
    if want is not None and want.type == ftype:
        numbers = ((*want.tau, want.dt_s) if ftype == proto.TORQUE
                   else (want.time_s, *want.q, *want.dq))
    if got is None:  # the reference refuses it or returns an ERROR; or the numbers' sum
        # overflows (finite numbers the reference takes: the caller then asks it)
        assert want is None or want.type != ftype or math.isinf(sum(numbers))
        return
    assert want is not None and want.type == ftype and got[4] == want.tick
    assert got[5:] == numbers


@pytest.mark.parametrize("data, ftype, tick", _frames_to_read())
def test_tick_values_takes_only_what_unpack_frame_takes_and_the_same_numbers(data, ftype,
                                                                               tick):
    assert_agrees(data, ftype, tick)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(ftype=st.sampled_from([proto.TORQUE, proto.STATE]), tick=st.integers(0, 2**64 - 1),
       numbers=st.lists(st.floats(width=64), min_size=7, max_size=7),
       flips=st.lists(st.tuples(st.integers(0, 71), st.integers(0, 7)), max_size=2),
       asked=st.sampled_from(["its tick", "any tick", "the next tick"]))
def test_tick_values_agrees_with_unpack_frame_on_any_frame(ftype, tick, numbers, flips, asked):
    if ftype == proto.TORQUE:
        data = bytearray(documented_torque(tick, numbers[:3], numbers[3]))
    else:
        data = bytearray(documented_state(tick, numbers[0], numbers[1:4], numbers[4:]))
    for i, bit in flips:  # anywhere: the length, the header, the numbers
        if i < len(data):
            data[i] ^= 1 << bit
    (n,) = struct.unpack_from("<I", data)
    if not 12 <= n <= len(data) - 4:  # a prefix the reader refuses or waits on
        with pytest.raises(proto.ProtocolError):
            proto.unpack_frame(bytes(data))
        return
    want_tick = {"its tick": tick, "any tick": None, "the next tick": (tick + 1) % 2**64}
    assert_agrees(bytes(data[:4 + n]), ftype, want_tick[asked])


def test_a_length_no_frame_can_have_is_refused_as_frame_length_refuses_it():
    for n in (0, 11, 349, 10**9):
        prefix = struct.pack("<I", n)
        with pytest.raises(proto.ProtocolError) as want:
            proto.frame_length(prefix)
        with pytest.raises(proto.ProtocolError) as got:
            proto.frame_length_from(b"xyz" + prefix, 3)
        assert str(got.value) == str(want.value)


# ------------------------------------------------------------------ frames over real TCP


@contextmanager
def tcp_pair():
    """A connected client and server socket on 127.0.0.1, both with TCP_NODELAY."""
    with socket.socket() as lsock:
        lsock.bind(("127.0.0.1", 0))
        lsock.listen(1)
        client = socket.create_connection(lsock.getsockname(), timeout=20)
        conn, _ = lsock.accept()
    with client, conn:
        for s in (client, conn):
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.settimeout(20)
        yield client, conn


def byte_by_byte(sock, data: bytes) -> threading.Thread:
    """Send ``data`` one byte per send (one TCP segment each with TCP_NODELAY), in a thread."""
    def run():
        for b in data:
            sock.sendall(bytes([b]))
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def read_all(reader: FrameReader, count: int) -> list[bytes]:
    out = []
    while len(out) < count:
        got = reader.next()
        if got is None:
            reader.fill()
            continue
        out.append(reader.frame_bytes(*got))
    return out


def test_frames_sent_byte_by_byte_are_read_whole_into_one_buffer():
    frames = [proto.pack_hello(q0=(0.0, 0.0, 1.5)), documented_torque(1, (1.0, 2.0, 3.0), 0.02),
              documented_state(1, 0.02, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0)), proto.pack_bye(1)]
    with tcp_pair() as (client, conn):
        reader = FrameReader(conn)
        buf = reader.buffer
        th = byte_by_byte(client, b"".join(frames))
        got = read_all(reader, len(frames))
        th.join(20)
        assert got == frames
        assert reader.buffer is buf and len(buf) == 4096  # never replaced, never grown


def test_many_frames_at_once_are_read_in_order_across_the_buffers_end():
    frames = [documented_torque(k, (k * 0.5, -k * 1.0, 0.25), 0.02) for k in range(1, 301)]
    with tcp_pair() as (client, conn):
        reader = FrameReader(conn)
        buf = reader.buffer
        client.sendall(b"".join(frames))  # 14400 bytes: more than the buffer holds
        got = read_all(reader, len(frames))
        assert got == frames and reader.buffer is buf and len(buf) == 4096


def test_an_oversized_length_is_refused_before_its_body_is_waited_for():
    with tcp_pair() as (client, conn):
        reader = FrameReader(conn)
        client.sendall(struct.pack("<I", 10**9))  # and nothing more
        while reader.end - reader.start < 4:
            reader.fill()
        with pytest.raises(proto.ProtocolError, match="frame of 1000000000 bytes"):
            reader.next()


def test_a_peer_that_closes_mid_frame_is_an_eof():
    with tcp_pair() as (client, conn):
        reader = FrameReader(conn)
        client.sendall(documented_torque(1, (0.0, 0.0, 0.0), 0.02)[:30])
        client.shutdown(socket.SHUT_WR)
        with pytest.raises(EOFError, match="30 bytes of a frame read"):
            read_all(reader, 1)


# ------------------------------------------------------------------ the server


def _in_process_states(q0, taus):
    plant = SimPlant(T1)
    plant.reset(q0, (0.0, 0.0, 0.0))
    return [plant.advance(tau, 0.02) for tau in taus]


TAUS = [tuple(T1.gravity((0.0, 0.0, 1.5)) * (1 + 0.01 * k)) for k in range(6)]


def test_the_server_reads_a_client_that_sends_byte_by_byte():
    want = _in_process_states((0.0, 0.0, 1.5), TAUS)
    with server() as where, socket.create_connection(where, timeout=20) as s:
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        byte_by_byte(s, proto.pack_hello(q0=(0.0, 0.0, 1.5))).join(20)
        assert read_frame(s, expect=proto.HELLO_OK).q == (0.0, 0.0, 1.5)
        for k, (tau, (q, dq)) in enumerate(zip(TAUS, want, strict=True), 1):
            byte_by_byte(s, proto.pack_torque(k, tau, 0.02)).join(20)
            data = s.recv(4096)
            while len(data) < 72:
                data += s.recv(4096)
            assert data == documented_state(k, _sum_dt(k), q, dq)
        s.sendall(proto.pack_bye(len(TAUS)))
        assert read_frame(s).name == "BYE"


def _sum_dt(k: int) -> float:
    t = 0.0
    for _ in range(k):
        t += 0.02
    return t  # the plant's time: the sum of the dt received


def test_the_server_answers_frames_that_arrive_together_in_order():
    want = _in_process_states((0.0, 0.0, 1.5), TAUS)
    burst = proto.pack_hello(q0=(0.0, 0.0, 1.5)) + b"".join(
        proto.pack_torque(k, tau, 0.02) for k, tau in enumerate(TAUS, 1)) + proto.pack_bye(6)
    with server() as where, socket.create_connection(where, timeout=20) as s:
        s.sendall(burst)  # the whole session in one send
        assert read_frame(s, expect=proto.HELLO_OK).substeps == 4
        for k, (q, dq) in enumerate(want, 1):
            f = read_frame(s, expect=proto.STATE, tick=k)
            assert (f.q, f.dq, f.time_s) == (q, dq, _sum_dt(k))
        assert read_frame(s).name == "BYE"


# ------------------------------------------------------------------ the client


@contextmanager
def scripted_server(ticks: int, *, trickle: bool):
    """A plant server speaking the protocol with a real SimPlant, written with plain sockets.

    Each TORQUE must come in one recv (the client sends a frame with one send); each STATE
    is sent byte by byte when ``trickle``. Yields the address and the recv sizes it saw.
    """
    lsock = socket.socket()
    lsock.bind(("127.0.0.1", 0))
    lsock.listen(1)
    lsock.settimeout(20)
    sizes: list[int] = []

    def run():
        conn, _ = lsock.accept()
        with conn:
            conn.settimeout(20)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            h = read_frame(conn, expect=proto.HELLO).hello
            plant = SimPlant(NukawaModel(**h.params), substeps=h.substeps or None)
            q, dq = plant.reset(h.q0, h.dq0)
            conn.sendall(proto.pack_hello_ok(plant.substeps(h.ts_s), q, dq))
            for k in range(1, ticks + 1):
                data = conn.recv(4096)
                sizes.append(len(data))
                f = proto.unpack_frame(data, expect=proto.TORQUE, tick=k)
                q, dq = plant.advance(f.tau, f.dt_s)
                state = proto.pack_state(k, k * f.dt_s, q, dq)
                if trickle:
                    for b in state:
                        conn.sendall(bytes([b]))
                else:
                    conn.sendall(state)
            read_frame(conn, expect=proto.BYE)
            conn.sendall(proto.pack_bye(ticks))

    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        yield lsock.getsockname(), sizes
    finally:
        th.join(20)
        lsock.close()


@pytest.mark.parametrize("trickle", [False, True])
def test_the_client_sends_one_frame_a_send_and_reads_a_trickled_state_whole(trickle):
    want = _in_process_states((0.0, 0.0, 1.5), TAUS)
    with scripted_server(len(TAUS), trickle=trickle) as (where, sizes):
        plant = TcpPlant(*where, timeout_s=20)
        out, inbox = plant.send_buffer, plant.reader.buffer
        plant.reset((0.0, 0.0, 1.5), (0.0, 0.0, 0.0))
        sock = plant.reader.sock
        assert sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)
        assert sock.gettimeout() is None  # blocking: the kernel's timeout, no poll per call
        got = [plant.advance(list(tau), 0.02) for tau in TAUS]
        plant.close()
    assert got == want  # to the bit
    assert sizes == [48] * len(TAUS)  # each TORQUE arrived whole, in one piece
    assert plant.send_buffer is out and plant.reader.buffer is inbox  # the same every tick
    assert len(out) == 48 and len(inbox) == 4096


def test_the_five_bar_client_refills_its_state_and_returns_a_copy_to_keep():
    model = FiveBarModel.table2(0.458, 0.386, 70.0)
    q0 = model.actuated_from_heel(0.6, 0.3)[0][0]
    local = FiveBarPlant(model, q0)
    want = [local.step((0.0, 0.0)) for _ in range(3)]  # no torque: the leg falls
    with server(max_sessions=1) as (host, port):
        plant = TcpFiveBarPlant(host, port, model, timeout_s=20)
        plant.start(q0, (0.0, 0.0))
        state = plant.state
        steps = [plant.step((0.0, 0.0)) for _ in range(3)]
        plant.close()
    assert all(np.array_equal(a, b) for a, b in zip(steps, want, strict=True))  # to the bit
    assert not np.array_equal(steps[0], steps[2])  # each kept state is its own tick's
    assert plant.state is state and np.array_equal(state, steps[-1])  # refilled, not replaced
    assert all(s is not state and not np.shares_memory(s, state) for s in steps)
