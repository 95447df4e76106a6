"""`--realtime`: ticks paced to the wall clock, deadline misses and the safe action.

The slow controller below is a real controller that takes longer than Ts on chosen ticks (it
sleeps inside its own step, which its own compute time includes). No test asserts on speed
except that a miss happened where the controller was slow, and only there.
"""

from __future__ import annotations

import json
import shutil
import time

import numpy as np
import pytest
from helpers import run_cli as _run
from test_cli_replay import ref_csv  # noqa: F401  (the fixture: a reference from the CLI)
from test_protocol_tcp import server

from gonioflow.replay import SimPlant, Supervisor, replay, scores
from gonioflow.replay.realtime import SAFE_GRAVITY_HOLD, SAFE_LAST_TORQUE, gravity_hold
from gonioflow.replay.report import TRACE_COLUMNS, trace_csv
from gonioflow.replay.tcp import TcpPlant
from gonioflow.sim import ComputedTorqueController, NukawaModel

TS = 0.02


class SlowController(ComputedTorqueController):
    """The computed-torque controller, taking ``slow_s`` longer on the ticks in ``slow``."""

    def __init__(self, model, *, slow, slow_s, **kwargs):
        super().__init__(model, **kwargs)
        self.slow, self.slow_s, self.calls = set(slow), slow_s, 0

    def step(self, q, dq, q_d, dq_d=None, ddq_d=None):
        start = time.perf_counter()
        tau = super().step(q, dq, q_d, dq_d, ddq_d)
        if self.calls in self.slow:
            time.sleep(self.slow_s)
        self.calls += 1
        self.compute_times_s[-1] = time.perf_counter() - start
        return tau


def _reference(n):
    t = np.arange(n) * TS
    q = np.stack([np.radians(10 * np.sin(np.pi * t / 3)),
                  np.radians(-30 * np.sin(np.pi * t / 2) ** 2), 0 * t + np.pi / 2], 1)
    dq = np.gradient(q, TS, axis=0)
    return t, q, dq, np.gradient(dq, TS, axis=0)


def test_a_short_realtime_replay_has_no_misses_and_small_lateness():
    m = NukawaModel.table1()
    ref = _reference(51)  # 1 s
    r = replay(*ref, plant=SimPlant(m), controller=ComputedTorqueController(m),
               supervisor=Supervisor(None), realtime=True)
    assert r.completed and r.n_ticks == 51
    rt = r.realtime
    assert rt.lateness_s.shape == (51,) and np.all(rt.lateness_s >= 0)
    assert not rt.late.any() and not rt.safe_action.any() and rt.misses == ()
    assert rt.lateness_s.max() < TS / 2  # small against the period
    s = scores(r)["realtime"]
    assert s["deadline_misses"] == 0 and s["safe_action_ticks"] == 0 and s["misses"] == []
    assert s["ticks"] == 51 and s["lateness_s"]["max"] == rt.lateness_s.max()
    assert set(s) >= {"lateness_s", "jitter_s", "deadline_misses", "safe_action_ticks", "wall_s"}
    assert set(s["lateness_s"]) == {"mean", "p50", "p99", "max"}
    assert s["wall_s"] >= 50 * TS  # it was paced: it did not run as fast as possible
    # the states follow the same physics as the fast replay (no miss: the same torques)
    fast = replay(*ref, plant=SimPlant(m), controller=ComputedTorqueController(m),
                  supervisor=Supervisor(None))
    assert np.array_equal(fast.tau, r.tau) and np.array_equal(fast.q, r.q)
    assert fast.realtime is None and "realtime" not in scores(fast)
    assert trace_csv(fast).splitlines()[0].split(",") == TRACE_COLUMNS


def test_a_slow_controller_misses_exactly_where_it_is_slow_and_gets_the_safe_action():
    m = NukawaModel.table1()
    run, single = [10, 11, 12], 30  # three slow ticks in a row, then one alone
    ctrl = SlowController(m, slow=[*run, single], slow_s=1.15 * TS)
    r = replay(*_reference(41), plant=SimPlant(m), controller=ctrl,
               supervisor=Supervisor(None), realtime=True)
    assert r.completed and r.n_ticks == 41
    rt = r.realtime
    assert np.flatnonzero(rt.late).tolist() == [*run, single]
    assert [x.tick for x in rt.misses] == [*run, single]
    assert [x.action for x in rt.misses] == ["last_torque", "gravity_hold", "gravity_hold",
                                             "last_torque"]
    assert all(x.overrun_s > 0 and x.time_s == x.tick * TS for x in rt.misses)
    assert [x.lateness_s for x in rt.misses] == rt.lateness_s[[*run, single]].tolist()
    assert rt.safe_action[run].tolist() == [SAFE_LAST_TORQUE, SAFE_GRAVITY_HOLD,
                                            SAFE_GRAVITY_HOLD]
    # the last torque, held for one tick only
    assert np.array_equal(r.tau[10], r.tau[9]) and np.array_equal(r.tau[single], r.tau[29])
    assert np.array_equal(r.saturated[10], r.saturated[9])
    # then the gravity hold: G(q) of the controller's model at the measured angles, clipped
    for k in (11, 12):
        tau, sat = gravity_hold(ctrl, r.q[k])
        assert np.array_equal(r.tau[k], tau) and r.saturated[k].tolist() == sat
        assert np.allclose(r.tau[k], np.clip(m.gravity(r.q[k]), -np.array(m.torque_limits_nm),
                                             m.torque_limits_nm))
    # the controller's own torque again as soon as it is in time
    assert rt.safe_action[13] == 0 and not np.array_equal(r.tau[13], r.tau[12])
    s = scores(r)["realtime"]
    assert s["deadline_misses"] == 4 and s["safe_action_ticks"] == 4
    assert (s["last_torque_ticks"], s["gravity_hold_ticks"]) == (2, 2)
    assert [x["tick"] for x in s["misses"]] == [*run, single]
    json.dumps(s)
    lines = trace_csv(r).splitlines()
    assert lines[0].split(",") == TRACE_COLUMNS + ["lateness_s", "late", "safe_action"]
    late = [int(row.split(",")[-2]) for row in lines[1:]]
    action = [int(row.split(",")[-1]) for row in lines[1:]]
    assert np.flatnonzero(late).tolist() == [*run, single]
    assert [action[k] for k in (*run, single)] == [1, 2, 2, 1]


def test_a_miss_at_the_first_tick_holds_gravity_at_once():
    m = NukawaModel.table1()
    ctrl = SlowController(m, slow=[0], slow_s=1.3 * TS)
    r = replay(*_reference(6), plant=SimPlant(m), controller=ctrl,
               supervisor=Supervisor(None), realtime=True)
    assert [(x.tick, x.action) for x in r.realtime.misses] == [(0, "gravity_hold")]
    assert np.array_equal(r.tau[0], gravity_hold(ctrl, r.q[0])[0])


def test_realtime_over_tcp_records_the_miss_too():
    m = NukawaModel.table1()
    ctrl = SlowController(m, slow=[5], slow_s=1.3 * TS)
    with server() as (host, port), TcpPlant(host, port, timeout_s=5) as plant:
        r = replay(*_reference(16), plant=plant, controller=ctrl, supervisor=Supervisor(None),
                   realtime=True)
    assert r.completed and [x.tick for x in r.realtime.misses] == [5]
    assert np.array_equal(r.tau[5], r.tau[4])


@pytest.fixture(scope="module")
def short_ref(ref_csv, tmp_path_factory):  # noqa: F811
    """A 1 s Reference CSV (and its sidecar), cut from the one `gonioflow reference` writes."""
    full = ref_csv
    d = tmp_path_factory.mktemp("short")
    lines = full.read_text().splitlines()
    out = d / "ref.csv"
    out.write_text("\n".join(lines[:52]) + "\n")
    shutil.copy(full.with_suffix(".json"), d / "ref.json")
    return out




def test_cli_realtime_writes_the_realtime_block_and_columns(short_ref, tmp_path, capsys):
    opts = ["--friction-compensation", "--path-tolerance-deg", "45"]
    code, out, err = _run(["replay", str(short_ref), "-o", str(tmp_path / "rt"), "--realtime",
                           *opts], capsys)
    assert code == 0, err
    assert "realtime: lateness max" in out and "deadline misses 0" in out
    doc = json.loads((tmp_path / "rt" / "scores.json").read_text())
    assert doc["realtime"]["ticks"] == doc["ticks"] == 51
    assert doc["inputs"]["realtime"]["paced"] is True
    head = (tmp_path / "rt" / "trace.csv").read_text().splitlines()[0].split(",")
    assert head[-3:] == ["lateness_s", "late", "safe_action"]
    assert "Real time" in (tmp_path / "rt" / "report.html").read_text()
