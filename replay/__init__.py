"""gonioflow.replay: a reference replayed through the controller against the plant, and scored.

Pure computation: arrays in, results and JSON-ready dicts out. The loop
(:func:`~gonioflow.replay.loop.replay`) runs the computed-torque controller of
:mod:`gonioflow.sim` at ``Ts`` against a plant behind a two-call interface
(:mod:`gonioflow.replay.plant`), watched by a safety supervisor
(:mod:`gonioflow.replay.supervisor`); :func:`~gonioflow.replay.scores.scores` scores it.
See ``docs/replay.md``.

Examples
--------
>>> import numpy as np
>>> from gonioflow.sim import ComputedTorqueController, NukawaModel
>>> from gonioflow.replay import SimPlant, Supervisor, replay, scores
>>> m = NukawaModel.table1()
>>> t = np.arange(101) * 0.02
>>> q = np.stack([0 * t, np.radians(-20 * np.sin(np.pi * t / 2) ** 2), 0 * t + np.pi / 2], 1)
>>> dq = np.gradient(q, 0.02, axis=0)
>>> r = replay(t, q, dq, np.gradient(dq, 0.02, axis=0), plant=SimPlant(m),
...            controller=ComputedTorqueController(m), supervisor=Supervisor(None))
>>> s = scores(r)
>>> s["completed"], round(s["joints"]["knee"]["max_abs_error_deg"], 2)  # friction: uncompensated
(True, 4.54)
"""

from gonioflow.replay.loop import ReplayError, ReplayResult, replay
from gonioflow.replay.plant import Plant, SimPlant
from gonioflow.replay.scores import scores
from gonioflow.replay.supervisor import SafetyStop, Supervisor

__all__ = ["Plant", "ReplayError", "ReplayResult", "SafetyStop", "SimPlant", "Supervisor",
           "replay", "scores"]
