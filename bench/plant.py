"""Benchmark: the simulated Nukawa robot under computed-torque control, in process.

Prints the time of one controller step and of one plant period (torque held over Ts = 0.02 s,
4 Runge-Kutta steps), the real-time factor of a 60 s closed-loop replay of a smooth reference
(repetitions of a supine leg press), and, run in the same process as a baseline, the same replay
written naively with numpy (the model's array methods, ``np.linalg.solve``). Targets (issue 5):
a controller step under 20 us, and 60 s simulated in under 0.2 s (300 times real time).

Run: ``python bench/plant.py [--seconds S]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def best_of(fn, repeat: int = 5) -> float:
    """Smallest wall time of ``repeat`` calls of ``fn``, s."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def smooth_reference(seconds: float, ts: float):
    """A leg press repeated in 6 s cycles (robot joints, rad) with exact derivatives."""
    t = np.arange(round(seconds / ts) + 1) * ts
    w = 2 * np.pi / 6.0
    lo, hi = np.radians([40.0, -55.0, 65.0]), np.radians([100.0, -10.0, 81.0])
    amp = (hi - lo) / 2
    phase = w * t[:, None]
    q = lo + amp * (1 - np.cos(phase))
    dq = amp * w * np.sin(phase)
    ddq = amp * w * w * np.cos(phase)
    return q, dq, ddq


def naive_replay(model, q_ref, dq_ref, ddq_ref, ts: float, substeps: int, kp=150.0, kd=15.0):
    """The same closed loop on numpy arrays: the baseline."""
    limits = np.asarray(model.torque_limits_nm)
    q, dq = q_ref[0].copy(), dq_ref[0].copy()
    h = ts / substeps
    out = [q]
    for k in range(q_ref.shape[0] - 1):
        u = ddq_ref[k] + kp * (q_ref[k] - q) + kd * (dq_ref[k] - dq)
        tau = model.mass_matrix(q) @ u + model.coriolis(q, dq) + model.gravity(q)
        tau = np.clip(tau, -limits, limits)
        for _ in range(substeps):
            f = model.forward_dynamics
            a1 = f(q, dq, tau)
            a2 = f(q + h / 2 * dq, dq + h / 2 * a1, tau)
            a3 = f(q + h / 2 * (dq + h / 2 * a1), dq + h / 2 * a2, tau)
            a4 = f(q + h * (dq + h / 2 * a2), dq + h * a3, tau)
            q = q + h / 6 * (dq + 2 * (dq + h / 2 * a1) + 2 * (dq + h / 2 * a2) + (dq + h * a3))
            dq = dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        out.append(q)
    return np.array(out)


def main() -> None:
    """Time the controller, the plant and the replay; print the figures against the targets."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="replay length, s")
    args = parser.parse_args()

    from gonioflow.sim import NukawaModel
    from gonioflow.sim.controller import ComputedTorqueController, simulate
    from gonioflow.sim.integrate import DEFAULT_TS_S, advance, substeps_for

    model = NukawaModel.table1()
    ts = DEFAULT_TS_S
    n_sub = substeps_for(model, ts)
    q_ref, dq_ref, ddq_ref = smooth_reference(args.seconds, ts)
    ctc = ComputedTorqueController(model)

    # one controller step through the public API (numpy arrays in and out, timed by itself)
    q, dq = q_ref[10] + 0.01, dq_ref[10]
    n = 20000
    step_s = best_of(lambda: [ctc.step(q, dq, q_ref[10], dq_ref[10], ddq_ref[10])
                              for _ in range(n)]) / n
    self_timed = np.median(ctc.compute_times_s[-n:])
    # one plant period through the public API
    tau = ctc.step(q, dq, q_ref[10], dq_ref[10], ddq_ref[10])
    m = 3000
    period_s = best_of(lambda: [advance(model, q, dq, tau) for _ in range(m)]) / m

    # the replay: controller and plant together, as the HIL loop runs
    replay_s = best_of(lambda: simulate(model, ctc, q_ref[0], q_ref, dq_ref, ddq_ref,
                                        dq0=dq_ref[0]), repeat=3)
    res = simulate(model, ctc, q_ref[0], q_ref, dq_ref, ddq_ref, dq0=dq_ref[0])
    tick_us = 1e6 * res.compute_s
    n_periods = q_ref.shape[0] - 1

    # the naive numpy baseline on the first few seconds, scaled to the whole replay
    n_naive = min(n_periods, 250)
    naive_s = best_of(lambda: naive_replay(model, q_ref[:n_naive + 1], dq_ref[:n_naive + 1],
                                           ddq_ref[:n_naive + 1], ts, n_sub), repeat=1)
    naive_q = naive_replay(model, q_ref[:n_naive + 1], dq_ref[:n_naive + 1],
                           ddq_ref[:n_naive + 1], ts, n_sub)
    same = float(np.abs(naive_q - res.q[:n_naive + 1]).max())
    naive_full_s = naive_s * n_periods / n_naive

    print(f"controller step (ComputedTorqueController.step, arrays in/out): {1e6 * step_s:.1f} us"
          f" (its own timing: median {1e6 * self_timed:.1f} us); target < 20 us: "
          f"{'met' if step_s < 20e-6 else 'NOT met'}")
    print(f"controller tick inside simulate (float path): mean {tick_us.mean():.1f} us, "
          f"sd {tick_us.std():.1f} us, max {tick_us.max():.0f} us "
          f"(the paper: 11.5 ms mean on a BeagleBone Black)")
    print(f"plant period (advance: torque held {ts:g} s, {n_sub} RK4 steps): "
          f"{1e6 * period_s:.1f} us")
    print(f"replay of {args.seconds:g} s ({n_periods} periods) of a smooth reference: "
          f"{replay_s:.3f} s, real-time factor {args.seconds / replay_s:.0f}; target < 0.2 s "
          f"per 60 s: {'met' if replay_s * 60 / args.seconds < 0.2 else 'NOT met'}")
    print(f"naive numpy implementation (same loop, model's array methods, np.linalg.solve): "
          f"{naive_full_s:.2f} s for the same replay (from {n_naive} periods); "
          f"ratio naive / fast {naive_full_s / replay_s:.1f}x; trajectories agree to "
          f"{same:.1e} rad")
    print(f"tracking: largest |q_ref - q| {np.degrees(np.abs(res.error_rad).max()):.3f} deg, "
          f"motors saturated: {bool(res.saturated.any())}")

    # a plant from Tables 2 and 3: the 4.25 %-of-height foot link makes friction stiff
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        subject = NukawaModel.from_subject(height_m=1.70, mass_kg=70)
    sub_ctc = ComputedTorqueController(subject)
    sub_s = best_of(lambda: simulate(subject, sub_ctc, q_ref[0], q_ref, dq_ref, ddq_ref,
                                     dq0=dq_ref[0]), repeat=1)
    print(f"the same replay on the plant of a 1.70 m, 70 kg subject ({substeps_for(subject, ts)} "
          f"RK4 steps per period, for its stiff 7 cm foot link): {sub_s:.2f} s, real-time "
          f"factor {args.seconds / sub_s:.0f}")


if __name__ == "__main__":
    main()
