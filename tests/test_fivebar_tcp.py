"""The five-bar device over TCP: `plant serve` builds it from the HELLO, the trace is the same.

Real TCP on 127.0.0.1 (the server of `gonioflow plant serve` in a thread, or a scripted one
that speaks the protocol with a real FiveBarPlant and then dies). The in-process replay is
the compiled loop of :func:`replay_fivebar`; the TCP replay is the tick-by-tick law of
:func:`replay_fivebar_stepped` against the server: they must agree to the last bit. The
HELLO's byte layout is written out by hand from docs/replay.md's table. Timeouts here only
bound a broken test; no assertion depends on the wall clock.
"""

from __future__ import annotations

import json
import math
import socket
import struct

import numpy as np
import pytest
from helpers import run_cli as run
from helpers import scripted_plant_server
from test_cli_fivebar_replay import SHIPPED, heel_ref  # noqa: F401  (the fixture)
from test_protocol_tcp import server

from gonioflow.replay import protocol as proto
from gonioflow.replay.tcp import PlantConnectionError, TcpFiveBarPlant, read_frame
from gonioflow.sim.fivebar_model import FiveBarModel, heel_from_leg
from gonioflow.sim.fivebar_plant import FiveBarPlant, replay_fivebar, replay_fivebar_stepped

MODEL = FiveBarModel.table2(0.458, 0.386, 70.0, friction_nms_rad=(1.5, 0.5),
                            torque_limits_nm=(40.0, 40.0))


def _heel_motion(n=251, model=None):
    """A bent-knee leg motion (hip 29..46 deg, knee 52..80 deg) as the device's Q1, Q2."""
    model = MODEL if model is None else model
    t = np.arange(n) * 0.02
    w, ah, ak = 2 * np.pi / 4.0, 0.15, 0.25
    rho1 = np.pi - (0.5 + ah * (1 - np.cos(w * t)))
    rho2 = 0.9 + ak * (1 - np.cos(w * t))
    d1, d2 = -ah * w * np.sin(w * t), ak * w * np.sin(w * t)
    a1, a2 = -ah * w * w * np.cos(w * t), ak * w * w * np.cos(w * t)
    return model.actuated_from_heel(*heel_from_leg(rho1, rho2, d1, d2, a1, a2,
                                                   model.geometry))


FIELDS = ("q", "dq", "tau", "tau_requested", "saturated", "time_s")


@pytest.mark.parametrize("law", [{}, {"friction_compensation": True, "kp": 100.0},
                                 {"controller_model": MODEL.with_params(
                                     segment_masses_kg=(12.0, 4.0))}])
def test_tcp_replay_equals_the_in_process_one_bit_for_bit(law):
    q, dq, ddq = _heel_motion()
    a = replay_fivebar(MODEL, q, dq, ddq, **law)  # the compiled loop when numba is there
    b = replay_fivebar(MODEL, q, dq, ddq, engine="python", **law)
    c = replay_fivebar_stepped(FiveBarPlant(MODEL, q[0]), MODEL, q, dq, ddq, **law)
    with server(max_sessions=1) as (host, port):
        plant = TcpFiveBarPlant(host, port, MODEL, ts_s=0.02, timeout_s=10)
        try:
            d = replay_fivebar_stepped(plant, MODEL, q, dq, ddq, **law)
        finally:
            plant.close()
        assert len(plant.round_trip_s) == d.tau.shape[0]
    assert a.stopped_at is None and d.lost is None and d.tau.shape[0] == 250
    assert a.saturated.any()  # the 40 N m limit is met: saturation is compared too
    for r in (b, c, d):
        for name in FIELDS:
            assert np.array_equal(getattr(a, name), getattr(r, name)), name


def test_a_singularity_on_the_server_is_error_plant_at_the_in_process_tick():
    # 20 N m cannot hold the leg: it falls into a singularity, in process and on the server
    weak = MODEL.with_params(torque_limits_nm=(20.0, 20.0))
    q, dq, ddq = _heel_motion(model=weak)
    a = replay_fivebar(weak, q, dq, ddq)
    assert a.stopped_at is not None and "singularity" in a.stop_reason
    ends = []
    with server(max_sessions=1, on_session_end=ends.append) as (host, port):
        plant = TcpFiveBarPlant(host, port, weak, ts_s=0.02, timeout_s=10)
        d = replay_fivebar_stepped(plant, weak, q, dq, ddq)
        plant.close()
    assert isinstance(d.lost, PlantConnectionError) and d.stopped_at is None
    assert "refused (plant)" in str(d.lost) and "singularity" in str(d.lost)
    assert d.tau.shape[0] == a.stopped_at  # the states up to the stop, to the bit
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(d, name)), name
    assert ends[0].reason == "plant not finite" or "singular" in ends[0].message
    assert ends[0].ticks == a.stopped_at + 1  # the TORQUE of that period, not answered


# ------------------------------------------------------------------ the HELLO


def test_documented_byte_layout_of_a_fivebar_hello():
    # docs/replay.md's table for device 1, written out by hand
    m, geo = MODEL, MODEL.geometry
    q0, dq0 = (2.5, 1.2, 0.0), (0.1, -0.2, 0.0)
    doubles = [geo.l1_m, geo.l2_m, geo.l3_m, geo.l4_m, geo.l5_m, geo.x_m, geo.thigh_m,
               geo.leg_m, *m.link_masses_kg, *m.link_centroids_m, *m.link_inertias_kgm2,
               *m.segment_masses_kg, *m.segment_centroids_m, *m.segment_inertias_kgm2, m.g,
               *m.friction_nms_rad, *m.torque_limits_nm, m.min_singular_deg,
               geo.min_heel_y_m]
    assert len(doubles) == 33
    by_hand = struct.pack("<IBBHQ", 348, 1, 2, 0, 0) + struct.pack(
        "<BBHId3d3d", 1, 0, 4, 0, 0.02, *q0, *dq0) + struct.pack(
        "<33d", *doubles) + struct.pack("<bbbBI", 1, -1, m.branch, 0, 0)
    data = proto.pack_hello(device="fivebar", params=proto.fivebar_params(m), ts_s=0.02,
                            substeps=4, q0=q0, dq0=dq0)
    assert data == by_hand and len(data) == proto.MAX_FRAME_BYTES
    h = proto.unpack_frame(data, expect=proto.HELLO).hello
    assert h.device == "fivebar" and h.params == proto.fivebar_params(m)


def _mutate(data: bytes, offset: int, fmt: str, value) -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


Q0 = tuple(float(v) for v in _heel_motion()[0][0])  # a pose the device takes
HELLO = proto.pack_hello(device="fivebar", params=proto.fivebar_params(MODEL), substeps=4,
                         q0=(*Q0, 0.0))
P0 = 16 + proto.HELLO_COMMON.size  # the device's block, after length, header, common part


@pytest.mark.parametrize("offset, fmt, value, words", [
    (P0 + 4 * 8, "<d", 2.5, "link length 2.5 m outside [0.01, 2] m"),  # L5
    (P0 + 5 * 8, "<d", -3.0, "x -3 m outside [-2, 2] m"),
    (P0 + 6 * 8, "<d", 0.0, "subject's thigh or leg 0 m outside [0.01, 2] m"),
    (P0 + 8 * 8, "<d", -0.1, "link mass -0.1 kg outside [0, 300] kg"),
    (P0 + 12 * 8, "<d", 5.0, "link centroid 5 m outside [0, 2] m"),
    (P0 + 24 * 8, "<d", 1e3, "segment inertia 1000 kg m^2 outside [0, 100] kg m^2"),
    (P0 + 26 * 8, "<d", 25.0, "g 25 m/s^2 outside [0, 20] m/s^2"),
    (P0 + 27 * 8, "<d", -1.0, "friction -1 N m s/rad outside [0, 1000] N m s/rad"),
    (P0 + 29 * 8, "<d", 0.0, "torque limit 0 N m outside (0, 100000] N m"),
    (P0 + 31 * 8, "<d", 0.0, "min_singular 0 deg outside (0, 45] deg"),
    (P0 + 264, "<b", 0, "mode_chain1 0 must be +1 or -1"),
    (P0 + 266, "<b", 3, "branch 3 must be +1 or -1"),
    (P0 + 267, "<B", 1, "knee 1: the plant serves the free knee (0) only"),
    (16 + 8 + 8 + 16, "<d", 0.5, "q0[2] and dq0[2] must be 0"),
])
def test_a_fivebar_hello_out_of_bounds_is_refused(offset, fmt, value, words):
    with pytest.raises(proto.ProtocolError) as exc:
        proto.unpack_frame(_mutate(HELLO, offset, fmt, value), expect=proto.HELLO)
    assert words in str(exc.value) and exc.value.code == proto.E_MODEL


def test_reserved_bytes_and_nonfinite_parameters_are_refused():
    with pytest.raises(proto.ProtocolError, match="reserved fields 7"):
        proto.unpack_frame(_mutate(HELLO, P0 + 268, "<I", 7), expect=proto.HELLO)
    with pytest.raises(proto.ProtocolError, match="non-finite"):
        proto.unpack_frame(_mutate(HELLO, P0 + 29 * 8, "<d", math.inf), expect=proto.HELLO)
    with pytest.raises(proto.ProtocolError, match="must be 336 for a fivebar"):
        proto.unpack_frame(_mutate(HELLO[:-8], 0, "<I", 340), expect=proto.HELLO)


def _hello_answer(host, port, data: bytes) -> proto.Frame:
    with socket.create_connection((host, port), timeout=10) as s:
        s.sendall(data)
        return read_frame(s)


def test_the_server_refuses_a_bad_hello_and_keeps_serving():
    ends = []
    # within bounds, but a model the plant refuses: L1 without inertia about its joint
    far = proto.fivebar_params(MODEL) | {"link_masses_kg": (0.0, 0.05575, 0.06877, 0.04765),
                                         "link_inertias_kgm2": (0.0, 1e-3, 1e-3, 1e-3)}
    unreachable = proto.pack_hello(device="fivebar", params=proto.fivebar_params(MODEL),
                                   substeps=4, q0=(0.1, 0.1, 0.0))
    with server(on_session_end=ends.append) as (host, port):
        f = _hello_answer(host, port, _mutate(HELLO, P0 + 4 * 8, "<d", 2.5))
        assert f.name == "ERROR" and proto.ERROR_NAMES[f.code] == "model"
        assert "link length 2.5 m" in f.reason
        f = _hello_answer(host, port, proto.pack_hello(device="fivebar", params=far,
                                                       substeps=4, q0=(*Q0, 0.0)))
        assert f.name == "ERROR" and proto.ERROR_NAMES[f.code] == "model", f.reason
        assert "L1 and L2 need inertia" in f.reason
        f = _hello_answer(host, port, unreachable)  # a pose the links cannot close on
        assert f.name == "ERROR" and proto.ERROR_NAMES[f.code] == "plant", f.reason
        with socket.create_connection((host, port), timeout=10) as s:  # tau3 is not a joint
            s.sendall(HELLO)
            assert read_frame(s, expect=proto.HELLO_OK).q[2] == 0.0
            s.sendall(proto.pack_torque(1, (0.0, 0.0, 1.0), 0.02))
            f = read_frame(s)
        assert f.name == "ERROR" and proto.ERROR_NAMES[f.code] == "torque"
        with socket.create_connection((host, port), timeout=10) as s:  # and it still serves
            s.sendall(HELLO)
            ok = read_frame(s, expect=proto.HELLO_OK)
            assert ok.q == (*Q0, 0.0) and ok.substeps == 4
            s.sendall(proto.pack_torque(1, (30.0, -5.0, 0.0), 0.02))
            st = read_frame(s, expect=proto.STATE, tick=1)
            s.sendall(proto.pack_bye(1))
            read_frame(s, expect=proto.BYE)
    held = FiveBarPlant(MODEL, Q0).step((30.0, -5.0))
    assert st.q == (held[0], held[1], 0.0) and st.dq == (held[2], held[3], 0.0)
    assert [e.reason for e in ends] == ["plant refused", "plant refused", "plant not finite",
                                        "torque refused", "bye"]


def test_a_server_for_one_device_refuses_the_other():
    with server(devices=("nukawa",)) as (host, port):
        f = _hello_answer(host, port, HELLO)
        assert proto.ERROR_NAMES[f.code] == "model"
        assert "serves the nukawa device only, not fivebar" in f.reason
        assert _hello_answer(host, port, proto.pack_hello()).name == "HELLO_OK"
    with server(devices=("fivebar",)) as (host, port):
        assert proto.ERROR_NAMES[_hello_answer(host, port, proto.pack_hello()).code] == "model"


# ------------------------------------------------------------------ the CLI


def test_cli_trace_over_tcp_is_the_in_process_trace(heel_ref, tmp_path, capsys):  # noqa: F811
    geo = tmp_path / "g.toml"
    geo.write_text(SHIPPED.replace("friction_nms_rad = [0.0, 0.0]",
                                   "friction_nms_rad = [1.5, 0.5]"))
    a, b = tmp_path / "a", tmp_path / "b"
    args = ["replay", str(heel_ref), "--device", "fivebar", "--geometry", str(geo),
            "--friction-compensation"]
    code, _, err = run([*args, "-o", str(a)], capsys)
    assert code == 0, err
    with server(max_sessions=1) as (host, port):
        url = f"tcp://{host}:{port}"
        code, text, err = run([*args, "--plant", url, "-o", str(b)], capsys)
    assert code == 0, err
    assert (a / "trace.csv").read_text() == (b / "trace.csv").read_text()
    da, db = (json.loads((d / "scores.json").read_text()) for d in (a, b))
    assert db["inputs"].pop("transport") == url and da["inputs"].pop("transport") == "in-process"
    assert da == db and db["verdict"]["status"] == "safe"


def _fivebar_plant(h):
    from gonioflow.replay.tcp import fivebar_model_from_params

    plant = FiveBarPlant(fivebar_model_from_params(h.params), h.q0[:2], h.dq0[:2],
                         ts_s=h.ts_s, substeps=h.substeps)

    def step(f):
        s = plant.step(f.tau[:2])
        return (*s[:2], 0), (*s[2:], 0)

    s = plant.state
    return h.substeps, (*s[:2], 0), (*s[2:], 0), step


def dying_server(ticks: int):
    """A plant server that answers ``ticks`` TORQUEs with a real FiveBarPlant, then closes."""
    return scripted_plant_server(_fivebar_plant, ticks, "close")


def test_cli_a_server_lost_mid_run_leaves_an_aborted_record(heel_ref, tmp_path,  # noqa: F811
                                                            capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run(["replay", str(heel_ref), "--device", "fivebar", "-o", str(a)], capsys)[0] == 0
    with dying_server(40) as (host, port):
        code, text, err = run(["replay", str(heel_ref), "--device", "fivebar", "--plant",
                               f"tcp://{host}:{port}", "-o", str(b)], capsys)
    assert code == 1, (text, err)
    assert "aborted: the plant was lost (connection lost)" in err and "tick 40" in err
    assert sorted(p.name for p in b.iterdir()) == sorted(p.name for p in a.iterdir())
    doc = json.loads((b / "scores.json").read_text())
    v = doc["verdict"]
    assert v["status"] == "aborted" and v["safe"] is False and doc["completed"] is False
    assert v["abort"]["reason"] == "connection lost" and v["abort"]["tick"] == 40
    assert v["abort"]["time_s"] == pytest.approx(0.8, abs=1e-12)
    full = (a / "trace.csv").read_text().splitlines()
    part = (b / "trace.csv").read_text().splitlines()
    assert len(part) == 1 + 40 and part == full[:41]  # the rows kept are the in-process ones
    last = np.loadtxt(a / "trace.csv", delimiter=",", skiprows=1)[40]
    assert v["abort"]["q_rad"][:2] == pytest.approx(last[3:5], abs=1e-9)


def test_cli_refusals_are_one_line(heel_ref, tmp_path, capsys):  # noqa: F811
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nobody listens there
    out = tmp_path / "rep"
    for extra, words in ((["--plant", f"tcp://127.0.0.1:{port}"], "no plant server"),
                         (["--plant", "http://x"], "must be tcp://HOST:PORT"),
                         (["--plant", f"tcp://127.0.0.1:{port}", "--realtime"], "--realtime")):
        code, text, err = run(["replay", str(heel_ref), "--device", "fivebar", "-o", str(out),
                               *extra], capsys)
        assert code == 2, (text, err)
        assert err.startswith("error: ") and err.count("\n") == 1 and words in err, err
        assert not out.exists()
    # a device the protocol cannot carry: a 400 kg first link (the geometry's; a subject's
    # mass past 500 kg is refused before, as not a person's)
    heavy = tmp_path / "heavy.toml"
    heavy.write_text(SHIPPED.replace("# link_masses_kg = [0.06877, 0.05575, 0.06877, 0.04765]",
                                     "link_masses_kg = [400.0, 0.05575, 0.06877, 0.04765]"))
    with server(max_sessions=1) as (host, port2):
        code, text, err = run(["replay", str(heel_ref), "--device", "fivebar", "--geometry",
                               str(heavy), "--plant",
                               f"tcp://{host}:{port2}", "-o", str(out)], capsys)
        assert code == 2, (text, err)
        assert err.startswith("error: --plant: ") and err.count("\n") == 1, err
        assert "link mass 400 kg outside [0, 300] kg" in err and not out.exists()
        assert _hello_answer(host, port2, HELLO).name == "HELLO_OK"  # it served nobody yet
