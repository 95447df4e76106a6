"""`--realtime`: ticks paced to a clock, deadline misses and the safe action.

The timing tests run on a :class:`SteppedClock`, injected into the loop: it moves only when
the loop waits for a tick or when the controller below "computes" (its step advances the clock
by a known time: ``base_s``, or ``slow_s`` on chosen ticks). So the misses, the lateness and
the safe actions are the same on every run, however loaded the machine; the expected ones
follow from that arithmetic, written out in each test. One smoke test runs on the wall clock
and asserts nothing that depends on how fast the machine is.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from helpers import run_cli as _run
from test_cli_replay import ref_csv  # noqa: F401  (the fixture: a reference from the CLI)
from test_protocol_tcp import server

from gonioflow.replay import SimPlant, Supervisor, replay, scores
from gonioflow.replay.loop import ReplayError
from gonioflow.replay.realtime import SAFE_GRAVITY_HOLD, SAFE_LAST_TORQUE, gravity_hold
from gonioflow.replay.report import TRACE_COLUMNS, trace_csv
from gonioflow.replay.tcp import TcpPlant
from gonioflow.sim import ComputedTorqueController, NukawaModel

TS = 0.02
BASE_S = 1e-3  # what the controller takes on an ordinary tick, on the stepped clock


class SteppedClock:
    """A clock that moves only when waited on or told to (``spend``); it starts at 1000 s."""

    def __init__(self, start_s=1000.0):
        self.t = start_s
        self.waits = 0

    def now(self):
        return self.t

    def sleep_until(self, t):
        self.waits += 1
        self.t = max(self.t, t)
        return self.t

    def spend(self, s):
        self.t += s


class SlowController(ComputedTorqueController):
    """The computed-torque controller, taking ``base_s`` on the clock, ``slow_s`` on ``slow``."""

    def __init__(self, model, *, clock, slow=(), slow_s=0.0, base_s=BASE_S, **kwargs):
        super().__init__(model, **kwargs)
        self.clock, self.base_s = clock, base_s
        self.slow, self.slow_s, self.calls = set(slow), slow_s, 0

    def step(self, q, dq, q_d, dq_d=None, ddq_d=None):
        tau = super().step(q, dq, q_d, dq_d, ddq_d)
        took = self.slow_s if self.calls in self.slow else self.base_s
        self.clock.spend(took)
        self.calls += 1
        self.compute_times_s[-1] = took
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
    clock = SteppedClock()
    r = replay(*ref, plant=SimPlant(m), controller=SlowController(m, clock=clock),
               supervisor=Supervisor(None), realtime=True, clock=clock)
    assert r.completed and r.n_ticks == 51
    rt = r.realtime
    assert rt.lateness_s.shape == (51,) and np.all(rt.lateness_s >= 0)
    assert not rt.late.any() and not rt.safe_action.any() and rt.misses == ()
    assert rt.lateness_s.max() < TS / 2  # small against the period
    # each tick starts on time: the controller's 1 ms is over long before the next tick
    assert np.all(rt.lateness_s == 0.0) and clock.waits == 51
    # paced: 50 periods to the last tick's start, then its 1 ms
    assert rt.wall_s == pytest.approx(50 * TS + BASE_S, abs=1e-9)
    s = scores(r)["realtime"]
    assert s["deadline_misses"] == 0 and s["safe_action_ticks"] == 0 and s["misses"] == []
    assert s["ticks"] == 51 and s["lateness_s"]["max"] == rt.lateness_s.max()
    assert set(s) >= {"lateness_s", "jitter_s", "deadline_misses", "safe_action_ticks", "wall_s"}
    assert set(s["lateness_s"]) == {"mean", "p50", "p99", "max"}
    assert s["wall_s"] >= 50 * TS  # it was paced: it did not run as fast as possible
    assert r.compute_s.tolist() == [BASE_S] * 51  # the controller's own figure, per tick
    # the states follow the same physics as the fast replay (no miss: the same torques)
    fast = replay(*ref, plant=SimPlant(m), controller=ComputedTorqueController(m),
                  supervisor=Supervisor(None))
    assert np.array_equal(fast.tau, r.tau) and np.array_equal(fast.q, r.q)
    assert fast.realtime is None and "realtime" not in scores(fast)
    assert trace_csv(fast).splitlines()[0].split(",") == TRACE_COLUMNS


def test_a_slow_controller_misses_exactly_where_it_is_slow_and_gets_the_safe_action():
    m = NukawaModel.table1()
    run, single = [10, 11, 12], 30  # three slow ticks in a row, then one alone
    clock = SteppedClock()
    ctrl = SlowController(m, clock=clock, slow=[*run, single], slow_s=1.15 * TS)
    r = replay(*_reference(41), plant=SimPlant(m), controller=ctrl,
               supervisor=Supervisor(None), realtime=True, clock=clock)
    assert r.completed and r.n_ticks == 41
    rt = r.realtime
    assert np.flatnonzero(rt.late).tolist() == [*run, single]
    assert [x.tick for x in rt.misses] == [*run, single]
    assert [x.action for x in rt.misses] == ["last_torque", "gravity_hold", "gravity_hold",
                                             "last_torque"]
    assert all(x.overrun_s > 0 and x.time_s == x.tick * TS for x in rt.misses)
    assert [x.lateness_s for x in rt.misses] == rt.lateness_s[[*run, single]].tolist()
    # a slow tick ends 0.15 Ts past its deadline; the run falls behind by that each tick and
    # catches up (the schedule does not slip) on tick 13, whose 1 ms fits in what is left
    behind = [0.0, 0.15 * TS, 0.30 * TS, 0.45 * TS]  # lateness of ticks 10, 11, 12, 13
    np.testing.assert_allclose(rt.lateness_s[10:14], behind, rtol=0, atol=1e-9)
    np.testing.assert_allclose([x.overrun_s for x in rt.misses],
                               [0.15 * TS, 0.30 * TS, 0.45 * TS, 0.15 * TS], rtol=0, atol=1e-9)
    assert rt.lateness_s[14] == 0.0 and rt.lateness_s[31] == pytest.approx(0.15 * TS, abs=1e-9)
    assert np.count_nonzero(rt.lateness_s) == 4  # ticks 11, 12, 13 and 31 only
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
    # the verdict: consecutive misses are one deadline violation, with the worst overrun
    found = Supervisor(None).violations(r)
    assert [(v.kind, v.joint, v.start_tick, v.end_tick) for v in found] == [
        ("deadline", None, 10, 12), ("deadline", None, single, single)]
    assert found[0].worst == pytest.approx(0.45 * TS, abs=1e-9) and found[0].limit == TS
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
    clock = SteppedClock()
    ctrl = SlowController(m, clock=clock, slow=[0], slow_s=1.3 * TS)
    r = replay(*_reference(6), plant=SimPlant(m), controller=ctrl,
               supervisor=Supervisor(None), realtime=True, clock=clock)
    assert [(x.tick, x.action) for x in r.realtime.misses] == [(0, "gravity_hold")]
    assert np.array_equal(r.tau[0], gravity_hold(ctrl, r.q[0])[0])


def test_realtime_over_tcp_records_the_miss_too():
    m = NukawaModel.table1()
    clock = SteppedClock()
    ctrl = SlowController(m, clock=clock, slow=[5], slow_s=1.3 * TS)
    with server() as (host, port), TcpPlant(host, port, timeout_s=5) as plant:
        r = replay(*_reference(16), plant=plant, controller=ctrl, supervisor=Supervisor(None),
                   realtime=True, clock=clock)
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
    # its sidecar says it so: a replay refuses samples that end before the sidecar's return
    # phase (a reference cut short by accident)
    side = json.loads(full.with_suffix(".json").read_text())
    end = float(lines[51].split(",")[0])
    side["phases_s"] = {"approach": [0.0, min(side["phases_s"]["approach"][1], end)],
                        "follow": [min(side["phases_s"]["approach"][1], end), end],
                        "return": [end, end]}
    (d / "ref.json").write_text(json.dumps(side))
    return out


def test_cli_realtime_writes_the_realtime_block_and_columns(short_ref, tmp_path, capsys):
    opts = ["--friction-compensation", "--path-tolerance-deg", "45"]
    code, out, err = _run(["replay", str(short_ref), "-o", str(tmp_path / "rt"), "--realtime",
                           *opts], capsys)
    # on the wall clock: how many misses depends on the machine's load, that there is a count;
    # a miss is a deadline violation of the verdict (exit 1), none and the replay is safe
    assert "realtime: lateness max" in out and re.search(r"deadline misses \d+", out)
    doc = json.loads((tmp_path / "rt" / "scores.json").read_text())
    missed = doc["realtime"]["deadline_misses"] > 0
    kinds = {v["kind"] for v in doc["verdict"]["violations"]}
    assert code == (1 if missed else 0), err
    assert kinds == ({"deadline"} if missed else set())
    assert doc["realtime"]["ticks"] == doc["ticks"] == 51
    assert doc["inputs"]["realtime"]["paced"] is True
    head = (tmp_path / "rt" / "trace.csv").read_text().splitlines()[0].split(",")
    assert head[-3:] == ["lateness_s", "late", "safe_action"]
    assert "Real time" in (tmp_path / "rt" / "report.html").read_text()


def test_on_the_wall_clock_a_realtime_replay_is_paced_and_completes():
    """The default clock (smoke test: nothing here depends on the machine's speed)."""
    m = NukawaModel.table1()
    r = replay(*_reference(11), plant=SimPlant(m), controller=ComputedTorqueController(m),
               supervisor=Supervisor(None), realtime=True)
    assert r.completed and r.n_ticks == 11 and r.realtime.lateness_s.shape == (11,)
    assert np.all(r.realtime.lateness_s >= 0)
    assert r.realtime.wall_s >= 10 * TS  # the last tick cannot start before its time


def test_a_clock_without_realtime_is_refused():
    m = NukawaModel.table1()
    with pytest.raises(ReplayError, match="realtime=True"):
        replay(*_reference(3), plant=SimPlant(m), controller=ComputedTorqueController(m),
               clock=SteppedClock())
