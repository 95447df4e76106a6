"""A HIL replay whose plant dies mid-run leaves a record: trace to the last state, the abort.

The plant server here is a scripted one on 127.0.0.1 that speaks the protocol with a real
``SimPlant`` for a set number of ticks and then fails one way: it closes the connection, it
goes silent, or it breaks the protocol. The rows the replay kept are checked against the
in-process replay of the same reference, to the bit.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import heel_slide_reference_csv, scripted_plant_server
from helpers import run_cli as _run
from test_protocol_tcp import LOOSE, _reference
from test_realtime import SteppedClock

from gonioflow.replay import SimPlant, Supervisor, replay
from gonioflow.replay.tcp import TcpPlant
from gonioflow.sim import ComputedTorqueController, NukawaModel


def _sim_plant(h):
    plant = SimPlant(NukawaModel(**h.params), substeps=h.substeps or None)
    q, dq = plant.reset(h.q0, h.dq0)
    return plant.substeps(h.ts_s), q, dq, lambda f: plant.advance(f.tau, f.dt_s)


def dying_server(mode: str, ticks: int):
    """A plant server with a real SimPlant for ``ticks`` TORQUEs, then failing as ``mode`` says."""
    return scripted_plant_server(_sim_plant, ticks, mode)


MODES = [("close", "connection lost", "closed the connection"),
         ("silent", "no answer", "no answer within 0.5 s"),
         ("garbage", "protocol error", "STATE for tick 27, expected tick 21")]


@pytest.mark.parametrize("realtime", [False, True])
@pytest.mark.parametrize("mode, reason, words", MODES)
def test_a_lost_plant_returns_the_trace_up_to_its_last_state(mode, reason, words, realtime):
    m = NukawaModel.from_subject(height_m=1.7, mass_kg=65.0)
    ref = _reference(61)
    full = replay(*ref, plant=SimPlant(m), controller=ComputedTorqueController(m),
                  supervisor=Supervisor(None, **LOOSE))
    with dying_server(mode, 20) as where, TcpPlant(*where, m, timeout_s=0.5) as plant:
        # real time on a stepped clock: pacing without deadline misses a loaded machine makes
        r = replay(*ref, plant=plant, controller=ComputedTorqueController(m),
                   supervisor=Supervisor(None, **LOOSE), realtime=realtime,
                   clock=SteppedClock() if realtime else None)
    assert not r.completed and r.stop is None
    assert r.n_ticks == 21 and r.reference_ticks == 61  # ticks 0..20: every state given
    lost = r.abort
    assert (lost.reason, lost.tick, lost.time_s) == (reason, 20, 0.4)
    assert words in lost.message
    assert lost.q_rad == tuple(full.q[20]) and lost.dq_rad_s == tuple(full.dq[20])
    for name in ("q", "dq", "tau", "saturated"):  # the rows kept are the in-process ones
        assert np.array_equal(getattr(r, name), getattr(full, name)[:21]), name
    assert "no further torque" in lost.safe_action
    if realtime:
        assert r.realtime.lateness_s.shape == (21,)


@pytest.fixture(scope="module")
def ref_csv(tmp_path_factory):
    return heel_slide_reference_csv(tmp_path_factory.mktemp("ref"))


@pytest.mark.parametrize("mode, reason, words", MODES[1:2] + MODES[0:1])
def test_cli_an_aborted_hil_run_leaves_a_record(ref_csv, tmp_path, capsys, mode, reason,
                                                words):
    opts = ["--friction-compensation", "--subject-height-m", "1.7", "--subject-mass-kg",
            "60", "--path-tolerance-deg", "45"]
    with dying_server(mode, 30) as (host, port):
        code, out, err = _run(["replay", str(ref_csv), "-o", str(tmp_path / "tcp"), "--plant",
                               f"tcp://{host}:{port}", "--timeout-s", "0.5", *opts], capsys)
    assert code == 1, err
    assert err.startswith(f"aborted: the plant was lost ({reason}): plant server at "
                          f"tcp://{host}:{port}: ") and words in err
    assert err.rstrip().endswith(f"at t = 0.600 s (tick 30); outputs in {tmp_path / 'tcp'}")
    assert len(err.strip().splitlines()) == 1
    code_local, _, _ = _run(["replay", str(ref_csv), "-o", str(tmp_path / "local"), *opts],
                            capsys)
    assert code_local == 0
    tcp = (tmp_path / "tcp" / "trace.csv").read_text().splitlines()
    local = (tmp_path / "local" / "trace.csv").read_text().splitlines()
    assert len(tcp) == 1 + 31  # the header and ticks 0..30
    assert [r.rsplit(",", 1)[0] for r in tcp] == [r.rsplit(",", 1)[0] for r in local[:32]]
    doc = json.loads((tmp_path / "tcp" / "scores.json").read_text())
    assert doc["completed"] is False and doc["ticks"] == 31 and doc["stop"] is None
    v = doc["verdict"]
    assert (v["status"], v["safe"]) == ("aborted", False)
    assert v["abort"]["reason"] == reason and words in v["abort"]["message"]
    assert (v["abort"]["tick"], v["abort"]["time_s"]) == (30, 0.6)
    assert "no further torque" in v["abort"]["safe_action"]
    last = [float(x) for x in tcp[-1].split(",")]
    assert v["abort"]["q_rad"] == last[4:7] and v["abort"]["dq_rad_s"] == last[10:13]
    assert "ABORTED" in v["summary"]
    page = (tmp_path / "tcp" / "report.html").read_text()
    assert f"ABORTED: the plant was lost ({reason})" in page


def test_cli_a_plant_lost_before_its_first_state_is_a_one_line_error(ref_csv, tmp_path,
                                                                      capsys):
    with dying_server("close", 0) as (host, port):
        code, _, err = _run(["replay", str(ref_csv), "-o", str(tmp_path / "o"), "--plant",
                             f"tcp://{host}:{port}", "--timeout-s", "5"], capsys)
    assert code == 2
    assert err == (f"error: --plant: plant server at tcp://{host}:{port}: closed the "
                   "connection (before the first state came back)\n")
    assert not (tmp_path / "o").exists()
