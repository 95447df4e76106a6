"""Many plants and controllers at once: the kernel on arrays, one element per case.

A design-range sweep replays one reference for hundreds of subjects; stepping them one by one
spends its time in the interpreter. Here the same arithmetic as :mod:`gonioflow.sim.kernel`
(built by :func:`gonioflow.sim.kernel.build` from :func:`numpy.cos` and :func:`numpy.sin`,
the operations in the same order) runs on arrays with one element per case, so a batch of
``N`` cases costs little more than one.

Each case keeps its own numbers: its plant's own Runge-Kutta step count
(:func:`~gonioflow.sim.integrate.substeps_for`, 33-64 per period for subject plants), its
controller's model, gains, limits and friction compensation. A case needing fewer steps than
the batch's most gets steps of length zero, which leave a state exactly unchanged, so a case's
trajectory does not depend on the other cases in its batch, and agrees with the one-plant
kernel to rounding (numpy's ``cos`` and ``sin`` may differ from :mod:`math`'s in the last bit).

Examples
--------
>>> import numpy as np
>>> from gonioflow.sim import ComputedTorqueController, NukawaModel
>>> plants = [NukawaModel.from_subject(height_m=h, mass_kg=70.0) for h in (1.5, 1.8)]
>>> pb = PlantBatch(plants)
>>> cb = ControllerBatch([ComputedTorqueController(p) for p in plants])
>>> q = np.radians([0.0, 0.0, 90.0])
>>> s = pb.rest_state(q)
>>> tau, sat, _ = cb.torques(s, q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
>>> s = pb.advance(s, tau, 0.02)
>>> float(np.abs(np.stack(s[:3], -1) - q).max()) < 1e-12      # held by exactly G(q)
True
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from gonioflow.sim import kernel
from gonioflow.sim.controller import ComputedTorqueController, _law
from gonioflow.sim.errors import SimInputError
from gonioflow.sim.integrate import DEFAULT_TS_S, check_period, resolve_substeps
from gonioflow.sim.model import NukawaModel

accel_many, advance_many, ctc_many = kernel.build(np.cos, np.sin)
#: With this many cases or fewer to step, they are stepped one by one on floats (the
#: interpreter's cost per array operation outweighs the arithmetic below ~20 cases).
SCALAR_MAX_CASES = 12


def stack_constants(models: Sequence[NukawaModel]) -> tuple[np.ndarray, ...]:
    """The kernel's twelve constants of each model, as twelve arrays ``(N,)``.

    Examples
    --------
    >>> from gonioflow.sim import NukawaModel
    >>> k = stack_constants([NukawaModel.table1()] * 2)
    >>> len(k), k[0].shape
    (12, (2,))
    """
    models = list(models)
    if not models or not all(isinstance(m, NukawaModel) for m in models):
        raise SimInputError("need one or more NukawaModel")
    arr = np.array([m.kernel_constants for m in models], dtype=float)
    return tuple(np.ascontiguousarray(arr[:, i]) for i in range(arr.shape[1]))


class PlantBatch:
    """``N`` plants stepped together; a state is six arrays ``(q1, q2, q3, dq1, dq2, dq3)``.

    Parameters
    ----------
    models : sequence of NukawaModel
        The plants, one per case.
    ts_s : float
        The controller period over which a torque is held, s.
    substeps : int, optional
        Runge-Kutta steps per period for every plant; default each plant's own
        :func:`~gonioflow.sim.integrate.substeps_for` (an unstable count is refused).

    Examples
    --------
    >>> from gonioflow.sim import NukawaModel
    >>> pb = PlantBatch([NukawaModel.table1(), NukawaModel.from_subject(height_m=1.6,
    ...                                                                  mass_kg=60.0)])
    >>> pb.substeps.tolist()
    [4, 6]
    """

    def __init__(self, models: Sequence[NukawaModel], ts_s: float = DEFAULT_TS_S, *,
                 substeps: int | None = None) -> None:
        self.models = list(models)
        self.k = stack_constants(self.models)
        self.ts_s, _ = check_period(ts_s, 1)
        self.substeps = np.array([resolve_substeps(m, self.ts_s, substeps)
                                  for m in self.models])
        self.h_s = self.ts_s / self.substeps
        self._rows = [m.kernel_constants for m in self.models]
        self._h_list = self.h_s.tolist()
        self._n_list = self.substeps.tolist()

    def __len__(self) -> int:
        """The number of plants."""
        return len(self.models)

    def rest_state(self, q: ArrayLike) -> tuple[np.ndarray, ...]:
        """Every plant at angles ``q`` (3,), rad, at rest.

        Examples
        --------
        >>> from gonioflow.sim import NukawaModel
        >>> [a.tolist() for a in PlantBatch([NukawaModel.table1()]).rest_state([0, 1, 2])]
        [[0.0], [1.0], [2.0], [0.0], [0.0], [0.0]]
        """
        n = len(self)
        q = [float(v) for v in q]
        if len(q) != 3:
            raise SimInputError(f"q must have three angles, got {len(q)}")
        return (*(np.full(n, v) for v in q), *(np.zeros(n) for _ in range(3)))

    def advance(self, state: Sequence[np.ndarray], tau: Sequence[ArrayLike], dt_s: float, *,
                active: ArrayLike | None = None) -> tuple[np.ndarray, ...]:
        """The states after one period ``dt_s`` (the batch's ``ts_s``) under held torques.

        Parameters
        ----------
        state : six arrays (N,)
            Angles (rad) and velocities (rad/s).
        tau : three arrays (N,)
            Torques, N m.
        dt_s : float
            Must be the batch's period (the step counts were chosen for it), s.
        active : array (N,) of bool, optional
            Plants that move; the others keep their state exactly.

        Examples
        --------
        >>> import numpy as np
        >>> from gonioflow.sim import NukawaModel
        >>> pb = PlantBatch([NukawaModel.table1()] * 2)
        >>> s = pb.rest_state([0.0, 0.0, 0.0])
        >>> s = pb.advance(s, np.zeros((3, 2)), 0.02, active=np.array([True, False]))
        >>> bool(s[3][0] < 0), float(s[3][1])            # the first falls, the second waits
        (True, 0.0)
        """
        if dt_s != self.ts_s:
            raise SimInputError(f"this batch steps {self.ts_s:g} s periods, got {dt_s:g}")
        out = [np.array(a, dtype=float) for a in state]  # copies: the kernel updates in place
        idx = (np.arange(len(self)) if active is None
               else np.flatnonzero(np.asarray(active, dtype=bool)))
        t1, t2, t3 = (np.broadcast_to(np.asarray(t, dtype=float), out[0].shape) for t in tau)
        if idx.size <= SCALAR_MAX_CASES:  # a few plants: one by one on floats is faster
            adv = kernel.advance
            for i in idx.tolist():
                new = adv(self._rows[i], *(float(a[i]) for a in out), float(t1[i]),
                          float(t2[i]), float(t3[i]), self._h_list[i], self._n_list[i])
                for a, v in zip(out, new, strict=True):
                    a[i] = v
            return tuple(out)
        whole = idx.size == len(self)
        k = self.k if whole else tuple(c[idx] for c in self.k)
        n = self.substeps if whole else self.substeps[idx]
        h = self.h_s if whole else self.h_s[idx]
        sub = [a if whole else a[idx] for a in (*out, t1, t2, t3)]
        lo, hi = int(n.min()), int(n.max())
        s = advance_many(k, *sub[:6], *sub[6:], h, lo)
        for j in range(lo, hi):  # plants with fewer steps get steps of length 0
            s = advance_many(k, *s, *sub[6:], np.where(n > j, h, 0.0), 1)
        if whole:
            return s
        for a, v in zip(out, s, strict=True):
            a[idx] = v
        return tuple(out)


class ControllerBatch:
    """``N`` computed-torque controllers evaluated together (one mode for all).

    Each keeps its own model (for instance a mismatched one), gains, motor limits and
    friction compensation; the law is :class:`~gonioflow.sim.controller.ComputedTorqueController`'s,
    operation for operation.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim import ComputedTorqueController, NukawaModel
    >>> m = NukawaModel.table1()
    >>> cb = ControllerBatch([ComputedTorqueController(m, kp=k) for k in (100, 200)])
    >>> cb.kp[:, 0].tolist(), cb.ts_s
    ([100.0, 200.0], 0.02)
    """

    def __init__(self, controllers: Sequence[ComputedTorqueController]) -> None:
        self.controllers = list(controllers)
        if not self.controllers or not all(isinstance(c, ComputedTorqueController)
                                           for c in self.controllers):
            raise SimInputError("need one or more ComputedTorqueController")
        plans = self._plans = [c.plan for c in self.controllers]
        terms = {p[1:4] for p in plans}
        if len(terms) != 1:
            raise SimInputError("the controllers of a batch must share one mode")
        self.m_term, self.use_v, self.use_g = terms.pop()
        periods = {c.ts_s for c in self.controllers}
        if len(periods) != 1:
            raise SimInputError(f"the controllers of a batch must share one period, got "
                                f"{sorted(periods)}")
        self.ts_s = periods.pop()
        self.k = stack_constants([c.model for c in self.controllers])
        self.kp = np.array([p[4] for p in plans], dtype=float)
        self.kd = np.array([p[5] for p in plans], dtype=float)
        self.torque_limits_nm = np.array([p[6] for p in plans], dtype=float)
        self.kf = np.array([p[7] for p in plans], dtype=float)
        self._cols = [tuple(np.ascontiguousarray(a[:, j]) for j in range(3))
                      for a in (self.kp, self.kd, self.torque_limits_nm, self.kf)]

    def __len__(self) -> int:
        """The number of controllers."""
        return len(self.controllers)

    def torques(self, state: Sequence[np.ndarray], q_d: ArrayLike, dq_d: ArrayLike,
                ddq_d: ArrayLike, *, active: ArrayLike | None = None
                ) -> tuple[tuple, np.ndarray, tuple]:
        """Saturated torques, saturation flags ``(N, 3)`` and the law's unclipped torques.

        Parameters
        ----------
        state : six arrays (N,)
            Measured angles (rad) and velocities (rad/s) of each case.
        q_d, dq_d, ddq_d : three floats each
            The reference at this tick (shared by the batch).
        active : array (N,) of bool, optional
            The cases to compute; the others get zero torque, unsaturated.

        Returns
        -------
        (tau, saturated, demand)
            ``tau`` and ``demand`` are three arrays ``(N,)``, N m: the torque applied (clipped
            to the motor limits) and the one the law asked for.

        Examples
        --------
        >>> import numpy as np
        >>> from gonioflow.sim import ComputedTorqueController, NukawaModel
        >>> m = NukawaModel.table1()
        >>> cb = ControllerBatch([ComputedTorqueController(m)])
        >>> q = (0.0, 0.0, np.pi / 2)
        >>> tau, sat, demand = cb.torques((*map(np.atleast_1d, q), *np.zeros((3, 1))),
        ...                               (0.5, 0.0, np.pi / 2), (0, 0, 0), (0, 0, 0))
        >>> [round(float(t[0]), 1) for t in tau], sat.tolist()[0], round(float(demand[0][0]))
        ([768.5, 371.4, 97.8], [True, True, False], 2619)
        """
        ref = tuple(float(v) for v in (*q_d, *dq_d, *ddq_d))
        cases = len(self)
        idx = (np.arange(cases) if active is None
               else np.flatnonzero(np.asarray(active, dtype=bool)))
        if idx.size == cases and cases > SCALAR_MAX_CASES:
            return self._law(self.k, self._cols, state, ref)
        tau = [np.zeros(cases) for _ in range(3)]
        demand = [np.zeros(cases) for _ in range(3)]
        sat = np.zeros((cases, 3), dtype=bool)
        if idx.size <= SCALAR_MAX_CASES:  # one by one on floats: the same law, faster
            for i in idx.tolist():
                plan = self._plans[i]
                out = _law(plan, *(float(a[i]) for a in state), *ref)
                for j in range(3):
                    tau[j][i] = out[j]
                    demand[j][i] = out[6 + j]
                sat[i] = out[3:6]
        else:
            t_sub, sat[idx], d_sub = self._law(
                tuple(c[idx] for c in self.k),
                [tuple(c[idx] for c in cols) for cols in self._cols],
                tuple(a[idx] for a in state), ref)
            for j in range(3):
                tau[j][idx] = t_sub[j]
                demand[j][idx] = d_sub[j]
        return tuple(tau), sat, tuple(demand)

    def _law(self, k, cols, state, ref) -> tuple[tuple, np.ndarray, tuple]:
        """The law on arrays (as :func:`~gonioflow.sim.controller.control_law`, op for op)."""
        r1, r2, r3, v1, v2, v3, a1, a2, a3 = ref
        q1, q2, q3, d1, d2, d3 = state
        (kp1, kp2, kp3), (kd1, kd2, kd3), lim, (kf1, kf2, kf3) = cols
        if self.m_term == "u":
            u1 = a1 + kp1 * (r1 - q1) + kd1 * (v1 - d1)
            u2 = a2 + kp2 * (r2 - q2) + kd2 * (v2 - d2)
            u3 = a3 + kp3 * (r3 - q3) + kd3 * (v3 - d3)
        else:
            n = q1.shape
            u1, u2, u3 = np.full(n, a1), np.full(n, a2), np.full(n, a3)
        t = list(ctc_many(k, q1, q2, q3, d1, d2, d3, u1, u2, u3,
                          self.m_term is not None, self.use_v, self.use_g))
        sat = np.empty((q1.shape[0], 3), dtype=bool)
        demand = []
        for j, (kf, d) in enumerate(((kf1, d1), (kf2, d2), (kf3, d3))):
            tj = np.broadcast_to(t[j], q1.shape) + kf * d
            s = ~((-lim[j] <= tj) & (tj <= lim[j]))
            sat[:, j] = s
            demand.append(tj)
            t[j] = np.where(s, np.copysign(lim[j], tj), tj)
        return tuple(t), sat, tuple(demand)
