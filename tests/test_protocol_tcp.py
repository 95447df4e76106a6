"""The plant over TCP: frames packed and refused, a real loopback server, the CLI end to end.

Real sockets on 127.0.0.1 only (port 0); every server runs in a thread (or a subprocess)
bounded in time and is stopped by its test.
"""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest
from helpers import heel_slide_reference_csv
from helpers import run_cli as _run

from gonioflow.replay import SimPlant, Supervisor, replay
from gonioflow.replay import protocol as proto
from gonioflow.replay.tcp import PlantConnectionError, TcpPlant, read_frame, serve
from gonioflow.sim import ComputedTorqueController, NukawaModel

# ------------------------------------------------------------------ protocol (pure)


def test_every_frame_round_trips_bit_for_bit():
    x = (0.1 + 0.2, -1e-300, np.nextafter(1.0, 2.0))
    m = NukawaModel.from_subject(height_m=1.7, mass_kg=65.0, sex="female")
    data = proto.pack_hello(params=proto.nukawa_params(m), ts_s=0.02, substeps=6, q0=x,
                            dq0=(1, 2, 3))
    h = proto.unpack_frame(data, expect=proto.HELLO, tick=0).hello
    assert (h.device, h.ts_s, h.substeps, h.version) == ("nukawa", 0.02, 6, 2)
    assert h.q0 == x and h.dq0 == (1.0, 2.0, 3.0)
    # the whole plant, to the bit: the server's model is the client's
    assert NukawaModel(**h.params, source=m.source) == m
    assert NukawaModel(**h.params).kernel_constants == m.kernel_constants
    f = proto.unpack_frame(proto.pack_state(2**40, 12.34, x, x), expect=proto.STATE, tick=2**40)
    assert (f.tick, f.time_s, f.q, f.dq) == (2**40, 12.34, x, x)
    f = proto.unpack_frame(proto.pack_torque(5, x, 0.02), expect=proto.TORQUE, tick=5)
    assert (f.tau, f.dt_s) == (x, 0.02)
    f = proto.unpack_frame(proto.pack_hello_ok(4, x, x, 0.5), expect=proto.HELLO_OK)
    assert (f.substeps, f.q, f.dq, f.time_s) == (4, x, x, 0.5)
    assert proto.unpack_frame(proto.pack_bye(9)).tick == 9


def test_documented_byte_layout_of_a_torque_frame():
    data = proto.pack_torque(3, (1.0, 2.0, 3.0), 0.02)
    assert data == struct.pack("<IBBHQ4d", 44, proto.TORQUE, 2, 0, 3, 1.0, 2.0, 3.0, 0.02)
    z = (0.0,) * 3
    assert [len(f) for f in (proto.pack_hello(), proto.pack_hello_ok(4, z, z),
                             proto.pack_error(1, "x"), data, proto.pack_state(1, 0, z, z),
                             proto.pack_bye())] == [208, 80, 144, 48, 72, 16]


def test_documented_byte_layout_of_a_hello():
    # docs/replay.md's table, written out by hand: common part, then the Nukawa plant
    m = NukawaModel.from_subject(height_m=1.6, mass_kg=55.0, sex="male")
    q0, dq0 = (0.1, -0.2, 1.5), (0.0, 0.5, 0.0)
    by_hand = struct.pack("<IBBHQ", 204, 1, 2, 0, 0) + struct.pack(
        "<BBHId3d3d", 0, 0, 7, 0, 0.02, *q0, *dq0) + struct.pack(
        "<3d3d3d3d3dd", *m.lengths_m, *m.subject_masses_kg, *m.robot_masses_kg, *m.kfr,
        *m.torque_limits_nm, m.g)
    assert proto.pack_hello(params=proto.nukawa_params(m), ts_s=0.02, substeps=7, q0=q0,
                            dq0=dq0) == by_hand


def _mutate(data: bytes, offset: int, fmt: str, value) -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


TORQUE = proto.pack_torque(1, (0.0, 0.0, 0.0), 0.02)


@pytest.mark.parametrize("data, checks, code, words", [
    (_mutate(TORQUE, 5, "<B", 1), {}, proto.E_VERSION, "protocol version 1, this side speaks "
                                                       "version 2: run the same gonioflow"),
    (_mutate(TORQUE, 4, "<B", 99), {}, proto.E_MALFORMED, "unknown frame type 99"),
    (_mutate(TORQUE, 6, "<H", 1), {}, proto.E_MALFORMED, "reserved"),
    (TORQUE[:-8], {}, proto.E_MALFORMED, "length prefix says 44 bytes, the frame has 36"),
    (_mutate(TORQUE[:-8], 0, "<I", 36), {}, proto.E_MALFORMED, "payload of 24 bytes, must be 32"),
    (_mutate(TORQUE, 0, "<I", 10**6), {}, proto.E_MALFORMED, "frame of 1000000 bytes"),
    (TORQUE, {"tick": 2}, proto.E_TICK, "TORQUE for tick 1, expected tick 2"),
    (TORQUE, {"expect": proto.STATE}, proto.E_SEQUENCE, "got TORQUE, expected STATE"),
    (_mutate(TORQUE, 16, "<d", float("nan")), {}, proto.E_MALFORMED, "non-finite"),
    (_mutate(proto.pack_hello(), 24, "<d", float("inf")), {}, proto.E_MALFORMED, "non-finite"),
    (_mutate(proto.pack_hello(), 16, "<B", 7), {}, proto.E_MODEL, "unknown device kind 7"),
    (proto.pack_hello()[:-8], {}, proto.E_MALFORMED, "length prefix says 204"),
    (_mutate(proto.pack_hello()[:-8], 0, "<I", 196), {}, proto.E_MALFORMED,
     "HELLO payload of 184 bytes, must be 192 for a nukawa"),
])
def test_bad_frames_are_refused(data, checks, code, words):
    with pytest.raises(proto.ProtocolError, match=words.replace("(", r"\(")) as exc:
        proto.unpack_frame(data, **checks)
    assert exc.value.code == code


def test_bad_values_are_refused_when_packing():
    with pytest.raises(proto.ProtocolError, match="device must be one of"):
        proto.pack_hello(device="robot")
    with pytest.raises(proto.ProtocolError, match="Ts 1e"):
        proto.pack_hello(ts_s=1e6)
    with pytest.raises(proto.ProtocolError, match="tau must be finite"):
        proto.pack_torque(1, (1.0, float("inf"), 2.0), 0.02)
    with pytest.raises(proto.ProtocolError, match="q must be finite"):
        proto.pack_state(1, 0.02, (float("nan"), 0, 0), (0,) * 3)
    with pytest.raises(proto.ProtocolError, match="tau must be three numbers"):
        proto.pack_torque(1, (1.0, 2.0), 0.02)
    with pytest.raises(proto.ProtocolError, match="tick must be"):
        proto.pack_state(-1, 0.0, (0,) * 3, (0,) * 3)
    assert proto.unpack_frame(proto.pack_error(proto.E_BUSY, "é" * 100)).reason == "é" * 63


# ------------------------------------------------------------------ server and client


@contextmanager
def server(**kwargs):
    stop, ready, out = threading.Event(), [], []
    th = threading.Thread(target=lambda: out.append(serve(ready=ready.append, stop=stop,
                                                          **kwargs)), daemon=True)
    th.start()
    deadline = time.monotonic() + 60  # a hang guard: the compiled steps load first
    while not ready and th.is_alive() and time.monotonic() < deadline:
        time.sleep(0.005)
    assert ready, "the server did not start"
    try:
        yield ready[0]
    finally:
        stop.set()
        th.join(30)
        assert not th.is_alive(), "the server did not stop"


def _reference(n=301):
    t = np.arange(n) * 0.02
    q = np.stack([np.radians(10 * np.sin(np.pi * t / 3)),
                  np.radians(-30 * np.sin(np.pi * t / 2) ** 2), 0 * t + np.pi / 2], 1)
    dq = np.gradient(q, 0.02, axis=0)
    return t, q, dq, np.gradient(dq, 0.02, axis=0)


LOOSE = {"path_tolerance_deg": 90.0, "max_saturated_s": 1e6}  # every tick, whatever it tracks


@pytest.mark.parametrize("subject", [None, (1.7, 62.0, "female", None),
                                     (1.5, 50.0, "male", "table3"), (1.8, 80.0, "average", 0.3)])
def test_tcp_trace_equals_the_in_process_trace(subject):
    if subject is None:
        m = NukawaModel.table1()
    else:
        h, mass, sex, foot = subject
        m = NukawaModel.from_subject(height_m=h, mass_kg=mass, sex=sex, foot_link_m=foot)
    ref = _reference()
    a = replay(*ref, plant=SimPlant(m), controller=ComputedTorqueController(m),
               supervisor=Supervisor(None, **LOOSE))
    with server() as (host, port), TcpPlant(host, port, m, timeout_s=5) as plant:
        b = replay(*ref, plant=plant, controller=ComputedTorqueController(m),
                   supervisor=Supervisor(None, **LOOSE))
        assert plant.substeps(0.02) == SimPlant(m).substeps(0.02)
        assert len(plant.round_trip_s) == a.n_ticks - 1
    assert a.completed and b.completed and a.n_ticks == b.n_ticks == 301
    for name in ("q", "dq", "tau", "saturated"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name  # to the last bit


def test_server_keeps_serving_after_bad_clients_and_refuses_a_second_one():
    m = NukawaModel.table1()
    with server(idle_timeout_s=2) as (host, port):
        # a client that speaks another version
        with socket.create_connection((host, port), timeout=5) as s:
            s.sendall(_mutate(proto.pack_hello(), 5, "<B", 3))
            f = read_frame(s)
            assert (f.name, f.code) == ("ERROR", proto.E_VERSION)
        # an oversized frame
        with socket.create_connection((host, port), timeout=5) as s:
            s.sendall(struct.pack("<I", 10**9))
            assert read_frame(s).code == proto.E_MALFORMED
        # a wrong tick after a good hello, and a bad model
        with socket.create_connection((host, port), timeout=5) as s:
            s.sendall(proto.pack_hello(q0=(0, 0, 1)))
            assert read_frame(s, expect=proto.HELLO_OK).substeps == 4
            s.sendall(proto.pack_torque(2, (0, 0, 0), 0.02))
            f = read_frame(s)
            assert (f.code, f.reason) == (proto.E_TICK, "TORQUE for tick 2, expected tick 1")
        with socket.create_connection((host, port), timeout=5) as s:  # no mass on a link
            params = proto.nukawa_params() | {"subject_masses_kg": (0, 0, 0),
                                              "robot_masses_kg": (19, 9, 0)}
            s.sendall(proto.pack_hello(params=params))
            f = read_frame(s)
            assert f.code == proto.E_MODEL and "each link needs a mass" in f.reason
        # a client that leaves mid-run, then a second client while one runs
        with socket.create_connection((host, port), timeout=5) as s:
            s.sendall(proto.pack_hello())
            read_frame(s, expect=proto.HELLO_OK)
        first = TcpPlant(host, port, timeout_s=5)
        first.reset((0, 0, 1), (0, 0, 0))
        second = TcpPlant(host, port, timeout_s=5)
        with pytest.raises(PlantConnectionError, match=r"refused \(busy\)"):
            second.reset((0, 0, 1), (0, 0, 0))
        q, dq = first.advance(tuple(m.gravity((0, 0, 1))), 0.02)
        assert max(abs(v) for v in dq) < 1e-9
        first.close()
        # and a good client afterwards still gets the same states as in process
        ref = _reference(51)
        with TcpPlant(host, port, timeout_s=5) as plant:
            b = replay(*ref, plant=plant, controller=ComputedTorqueController(m),
                       supervisor=Supervisor(None))
    a = replay(*ref, plant=SimPlant(m), controller=ComputedTorqueController(m),
               supervisor=Supervisor(None))
    assert np.array_equal(a.q, b.q)


def test_max_sessions_returns_the_count():
    stop, ready, out = threading.Event(), [], []
    th = threading.Thread(target=lambda: out.append(
        serve(max_sessions=1, ready=ready.append, stop=stop)), daemon=True)
    th.start()
    while not ready:
        time.sleep(0.005)
    try:
        with TcpPlant(*ready[0], timeout_s=5) as plant:
            plant.reset((0, 0, 1), (0, 0, 0))
        th.join(5)
        assert out == [1]
    finally:
        stop.set()
        th.join(5)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connection_refused_is_a_clear_error():
    with pytest.raises(PlantConnectionError, match=r"no plant server at tcp://127\.0\.0\.1:\d+ "
                                                   r"\(connection refused\)"):
        TcpPlant("127.0.0.1", _free_port(), timeout_s=2).reset((0, 0, 0), (0, 0, 0))


def test_a_silent_server_times_out():
    with socket.socket() as lsock:  # listens, accepts (backlog), never answers
        lsock.bind(("127.0.0.1", 0))
        lsock.listen(1)
        # the 0.3 s timeout ended the wait (not a hang): the message names it
        with pytest.raises(PlantConnectionError, match="no answer within 0.3 s"):
            TcpPlant(*lsock.getsockname(), timeout_s=0.3).reset((0, 0, 0), (0, 0, 0))


def test_non_loopback_is_refused_unless_allowed():
    with pytest.raises(ValueError, match="not a loopback address"):
        serve("0.0.0.0", 0, max_sessions=0)
    assert serve("127.0.0.1", 0, max_sessions=0) == 0


# ------------------------------------------------------------------ the CLI


@pytest.fixture(scope="module")
def ref_csv(tmp_path_factory):
    return heel_slide_reference_csv(tmp_path_factory.mktemp("ref"))




def test_cli_plant_serve_once_and_replay_over_tcp(ref_csv, tmp_path, capsys):
    proc = subprocess.Popen([sys.executable, "-c", "from gonioflow.cli import main; main()",
                             "plant", "serve", "--once"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = _readline(proc, 20)
        assert line.startswith("listening on tcp://127.0.0.1:"), line
        url = line.split()[-1]
        opts = ["--friction-compensation", "--subject-height-m", "1.7",
                "--subject-mass-kg", "60", "--path-tolerance-deg", "45", "--sex", "male",
                "--foot-link-m", "0.3"]  # the subject options reach the plant server
        code, out, err = _run(["replay", str(ref_csv), "-o", str(tmp_path / "tcp"),
                               "--plant", url, *opts], capsys)
        assert code == 0, err
        assert proc.wait(20) == 0  # --once: it exits after the session
        ended = proc.stderr.read()
        assert ended.startswith("session 127.0.0.1:") and " ended: bye after " in ended
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    code_local, _, err_local = _run(["replay", str(ref_csv), "-o", str(tmp_path / "local"),
                                     *opts], capsys)
    assert (code_local, err_local.replace("local", "tcp")) == (code, err)
    tcp = (tmp_path / "tcp" / "trace.csv").read_text().splitlines()
    local = (tmp_path / "local" / "trace.csv").read_text().splitlines()
    # every column but the last (the controller's compute time, which differs run to run)
    assert [r.rsplit(",", 1)[0] for r in tcp] == [r.rsplit(",", 1)[0] for r in local]
    assert len(tcp) > 100
    doc = json.loads((tmp_path / "tcp" / "scores.json").read_text())
    assert doc["inputs"]["plant"]["transport"] == url
    assert doc["inputs"]["plant"]["lengths_m"] == pytest.approx([1.7 * 0.232, 1.7 * 0.247, 0.3])
    local_doc = json.loads((tmp_path / "local" / "scores.json").read_text())
    assert {k: v for k, v in doc["inputs"]["plant"].items() if k != "transport"} == {
        k: v for k, v in local_doc["inputs"]["plant"].items() if k != "transport"}


def _readline(proc, timeout_s):
    got = []
    th = threading.Thread(target=lambda: got.append(proc.stdout.readline()), daemon=True)
    th.start()
    th.join(timeout_s)
    assert got, "no listening line from gonioflow plant serve"
    return got[0].strip()


def test_cli_replay_without_a_server_is_refused_in_one_line(ref_csv, tmp_path, capsys):
    port = _free_port()
    code, out, err = _run(["replay", str(ref_csv), "-o", str(tmp_path / "o"),
                           "--plant", f"tcp://127.0.0.1:{port}"], capsys)
    assert code == 2
    assert err == (f"error: --plant: no plant server at tcp://127.0.0.1:{port} (connection "
                   "refused): start one with gonioflow plant serve\n")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("url", ["http://127.0.0.1:5", "tcp://127.0.0.1", "tcp://:5",
                                 "tcp://127.0.0.1:99999", "tcp://127.0.0.1:5/x"])
def test_cli_bad_plant_urls_are_refused(ref_csv, tmp_path, url, capsys):
    code, _, err = _run(["replay", str(ref_csv), "-o", str(tmp_path / "o"), "--plant", url],
                        capsys)
    assert code == 2 and err.startswith("error: --plant: must be tcp://HOST:PORT")


def test_cli_plant_serve_refuses_a_remote_host(capsys):
    code, _, err = _run(["plant", "serve", "--host", "0.0.0.0", "--once"], capsys)
    assert code == 2 and "not a loopback address: pass --allow-remote" in err
