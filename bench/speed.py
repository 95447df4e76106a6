"""Benchmark: the compiled kernels (issue 17) against their baselines, in one process.

Prints, each next to a baseline measured in the same run:

- the in-process replay of a 60 s smooth reference (``bench/plant.py``'s leg press) on Table
  1's plant and on a subject plant (1.70 m, 70 kg): ``replay`` with a ``SimPlant`` (the compiled
  loop) against the same replay through the float loop in pure Python (a plant whose
  ``advance`` calls ``gonioflow.sim.kernel.advance``: the loop as it ran before); targets
  >= 5000x and >= 1000x real time;
- ``NukawaModel``'s M + V + G for one state per call from Python (three calls, and
  ``dynamics_terms``' one), and per state in a batch of 10,000, against Pinocchio's ``crba``
  + ``nonLinearEffects`` on the same robot if Pinocchio is installed (``pip install pin``),
  else against the numpy transcription of the equations; targets <= 2x Pinocchio per call,
  batched >= 10x faster per state than Pinocchio per call; and ``forward_dynamics`` per
  call next to Pinocchio's ``aba`` (no target);
- the first-call cost of the compiled code in a fresh process: compiling (a cold cache) and
  loading numba's cache.

Run: ``python bench/speed.py``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plant import best_of, smooth_reference  # noqa: E402


class FloatPlant:
    """The plant of the float loop in pure Python (the baseline): kernel.advance per period."""

    def __init__(self, model, ts_s):
        from gonioflow.sim import kernel
        from gonioflow.sim.integrate import substeps_for

        self.adv, self.k = kernel.advance, model.kernel_constants
        self.n = substeps_for(model, ts_s)
        self.s = (0.0,) * 6

    def reset(self, q0, dq0):
        self.s = (*map(float, q0), *map(float, dq0))
        return self.s[:3], self.s[3:]

    def advance(self, tau, dt_s):
        self.s = self.adv(self.k, *self.s, *tau, dt_s / self.n, self.n)
        return self.s[:3], self.s[3:]


def replay_figures(seconds: float = 60.0) -> None:
    """The in-process replay, compiled and pure Python, Table 1 and subject plants."""
    from gonioflow.replay import SimPlant, Supervisor, replay
    from gonioflow.sim import ComputedTorqueController, NukawaModel

    ts = 0.02
    q, dq, ddq = smooth_reference(seconds, ts)
    t = np.arange(q.shape[0]) * ts
    loose = dict(path_tolerance_deg=1e6, max_saturated_s=1e6)
    for name, model, target in [("Table 1 plant", NukawaModel.table1(), 5000),
                                ("subject plant 1.70 m 70 kg",
                                 NukawaModel.from_subject(height_m=1.7, mass_kg=70), 1000)]:
        def run(plant, model=model):
            return replay(t, q, dq, ddq, plant=plant, controller=ComputedTorqueController(model),
                          supervisor=Supervisor(None, **loose))

        fast = run(SimPlant(model))
        slow = run(FloatPlant(model, ts))
        same = all(np.array_equal(getattr(fast, k), getattr(slow, k))
                   for k in ("q", "dq", "tau", "saturated"))
        s_fast = best_of(lambda run=run, model=model: run(SimPlant(model)), 7)
        s_slow = best_of(lambda run=run, model=model: run(FloatPlant(model, ts)), 2)
        print(f"replay {seconds:g} s, {name}: compiled {1e3 * s_fast:.1f} ms "
              f"({seconds / s_fast:,.0f}x real time), pure-Python float loop (baseline) "
              f"{1e3 * s_slow:.0f} ms ({seconds / s_slow:,.0f}x); {s_slow / s_fast:.0f}x faster; "
              f"traces bit-identical: {same}; target >= {target}x: "
              f"{'met' if seconds / s_fast >= target else 'NOT met'}")


def pinocchio_model(model):
    """The Nukawa leg as a Pinocchio model (planar RRR, point masses at the links' ends)."""
    import pinocchio as pin

    pm = pin.Model()
    parent, place = 0, pin.SE3.Identity()
    for i, (length, mass) in enumerate(zip(model.lengths_m, model.masses_kg, strict=True)):
        parent = pm.addJoint(parent, pin.JointModelRZ(), place, f"j{i}")
        pm.appendBodyToJoint(parent, pin.Inertia(mass, np.array([length, 0.0, 0.0]),
                                                 np.zeros((3, 3))), pin.SE3.Identity())
        place = pin.SE3(np.eye(3), np.array([length, 0.0, 0.0]))
    pm.gravity.linear = np.array([0.0, -model.g, 0.0])
    return pm, pm.createData()


def _per_call(fns: dict, reps: int, rounds: int = 15) -> dict:
    """Seconds per call of each ``fn`` (``reps`` calls a round), the best round of each.

    The functions take turns, round by round, so that a load from elsewhere on the shared
    machine falls on all of them alike.
    """
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(rounds):
        for name, fn in fns.items():
            best[name] = min(best[name], best_of(lambda fn=fn: [fn() for _ in range(reps)], 1))
    return {name: t / reps for name, t in best.items()}


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def model_figures() -> None:
    """M + V + G per call and per state in a batch, against Pinocchio or numpy.

    One state per call three ways: ``mass_matrix``, ``coriolis`` and ``gravity`` (three
    calls), ``dynamics_terms`` (one call, the three terms), and ``forward_dynamics``; each
    next to Pinocchio's ``crba`` + ``nonLinearEffects`` (``aba`` for forward dynamics)
    measured in the same rounds.
    """
    from gonioflow.sim import NukawaModel

    m = NukawaModel.table1()
    rng = np.random.default_rng(0)
    qs, dqs, taus = rng.normal(size=(3, 10_000, 3))
    q, dq, tau = qs[0].copy(), dqs[0].copy(), taus[0].copy()
    m.dynamics_terms(q, dq), m.forward_dynamics(q, dq, tau)  # compile / load
    m.mass_matrix(qs), m.coriolis(qs, dqs), m.gravity(qs)
    ours = {"three calls": lambda: (m.mass_matrix(q), m.coriolis(q, dq), m.gravity(q)),
            "one call": lambda: m.dynamics_terms(q, dq),
            "forward": lambda: m.forward_dynamics(q, dq, tau)}
    batch = best_of(lambda: (m.mass_matrix(qs), m.coriolis(qs, dqs), m.gravity(qs)), 5) / 10_000
    try:
        import pinocchio as pin
    except ImportError:
        pin = None
    if pin is not None:
        pm, pd = pinocchio_model(m)
        crba, nle, aba = pin.crba, pin.nonLinearEffects, pin.aba
        mm = crba(pm, pd, q)
        mm = np.triu(mm) + np.triu(mm, 1).T
        err = max(np.abs(mm - m.mass_matrix(q)).max(),
                  np.abs(nle(pm, pd, q, dq) - m.coriolis(q, dq) - m.gravity(q)).max(),
                  np.abs(aba(pm, pd, q, dq, tau - np.asarray(m.kfr) * dq)
                         - m.forward_dynamics(q, dq, tau)).max())
        times = _per_call({**ours, "base": lambda: (crba(pm, pd, q), nle(pm, pd, q, dq)),
                           "base forward": lambda: aba(pm, pd, q, dq, tau)}, 5_000)
        what = f"Pinocchio {pin.__version__} crba + nonLinearEffects"
        agree = f"; Pinocchio and ours agree to {err:.1e}"
    else:
        times = _per_call(ours, 5_000)
        times["base"] = numpy_mvg_time(m, q, dq)
        what, agree = "numpy transcription", ""
    ref = times["base"]
    for key, label in (("three calls", "mass_matrix + coriolis + gravity, three calls"),
                       ("one call", "dynamics_terms, one call")):
        t = times[key]
        print(f"NukawaModel M + V + G, one state per call ({label}): {1e6 * t:.2f} us; {what} "
              f"(baseline): {1e6 * ref:.2f} us; ratio {t / ref:.2f}; target <= 2x: "
              f"{_verdict(t <= 2 * ref)}")
    if "base forward" in times:
        print(f"NukawaModel forward_dynamics, one state per call: {1e6 * times['forward']:.2f} us; "
              f"Pinocchio aba (baseline): {1e6 * times['base forward']:.2f} us; ratio "
              f"{times['forward'] / times['base forward']:.2f} (no target){agree}")
    print(f"NukawaModel M + V + G, batched (10,000 states): {1e9 * batch:.0f} ns per state, "
          f"{ref / batch:.0f}x faster per state than the baseline per call; target >= 10x: "
          f"{_verdict(ref / batch >= 10)}")


def numpy_mvg_time(m, q, dq) -> float:
    """Time of the numpy transcription of M, V, G for one state (the baseline without pin).

    The transcription the model ran before it was compiled, kept in ``tests/test_jit.py``.
    """
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_jit import _numpy_model

    reps = 5_000
    return best_of(lambda: [_numpy_model(m, q, dq) for _ in range(reps)], 3) / reps


#: Every compiled entry point the package uses, first called in a fresh process: the plant
#: step, the replay loop (``run_case``), the model's one-state and batch functions.
_FIRST_CALLS = """
import time
t = time.perf_counter()
import numpy as np
from gonioflow.replay import SimPlant, Supervisor, replay
from gonioflow.sim import ComputedTorqueController, NukawaModel, jit
m = NukawaModel.table1()
jit.advance(np.array(m.kernel_constants), *(0.0,) * 9, 0.001, 1)
q = np.zeros((50, 3)) + [0.1, -0.5, 1.5]
replay(np.arange(50) * 0.02, q, 0 * q, 0 * q, plant=SimPlant(m),
       controller=ComputedTorqueController(m),
       supervisor=Supervisor(None, path_tolerance_deg=1e6, max_saturated_s=1e6))
x = np.array([0.1, 0.2, 0.3])
m.mass_matrix(x), m.coriolis(x, x), m.gravity(x), m.dynamics_terms(x, x)
m.forward_dynamics(x, x, x)
m.mass_matrix(q), m.coriolis(q, q), m.gravity(q), m.forward_dynamics(q, q, q)
print(time.perf_counter() - t)
"""


def _seconds(code: str, env: dict | None = None) -> float:
    return float(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                                text=True, env=env).stdout)


def startup_figure() -> None:
    """The compiled code's first calls in a fresh process: cache loaded, and cold (compiling).

    Cold: numba's cache in an empty temporary ``NUMBA_CACHE_DIR`` (the tree's own cache is
    left alone), then the same again with that cache written.
    """
    import os
    import tempfile

    base = min(_seconds("import time; t = time.perf_counter(); import numpy; "
                        "print(time.perf_counter() - t)") for _ in range(3))
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        cold = _seconds(_FIRST_CALLS, env)
        warm = min(_seconds(_FIRST_CALLS, env) for _ in range(3))
    print(f"compiled kernels, every entry point's first call in a fresh process: cold cache "
          f"(compiling) {cold:.1f} s, cache loaded {warm:.2f} s (import numpy alone: "
          f"{base:.2f} s)")


def main() -> None:
    """Print the figures."""
    replay_figures()
    model_figures()
    startup_figure()


if __name__ == "__main__":
    main()
