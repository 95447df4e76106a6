"""The robot's control period, shared by every stage that samples, steps or paces at it.

The Nukawa robot's controller runs at ``Ts = 0.02 s`` (50 Hz, paper 000): references are
sampled at it, the simulated plant holds each torque over it, the replay paces its ticks on
it. Defined here once; :data:`gonioflow.sim.integrate.DEFAULT_TS_S` is this value.

Examples
--------
>>> ROBOT_TS_S, ROBOT_RATE_HZ
(0.02, 50.0)
"""

from __future__ import annotations

#: The controller's sampling period, s.
ROBOT_TS_S = 0.02
#: The same as a rate, Hz.
ROBOT_RATE_HZ = 1.0 / ROBOT_TS_S
#: The longest motion a command simulates from a duration it is given, s (one hour: 180,000
#: periods; a session is minutes): ``validate-model`` and ``fivebar --paper-example``.
MAX_MOTION_S = 3600.0
