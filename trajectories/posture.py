"""Anatomical joint angles <-> robot joint angles, for a given backrest angle.

Robot joints (Nukawa paper) are relative angles, counter-clockwise positive, gravity along -y:
q1 is the thigh from the horizontal, q2 the shank relative to the thigh, q3 the foot relative to
the shank. With the backrest angle ``b`` (180 supine, 90 sitting or standing)::

    hip_flexion_deg        = q1_deg + (180 - b)
    knee_flexion_deg       = -q2_deg
    ankle_dorsiflexion_deg = q3_deg - 90

This is the mapping that makes the paper's three postures come out anatomically right
(supine q = (0, 0, 90) at b = 180, sitting q = (0, -90, 90) at b = 90: hip and knee flexed 90,
ankle neutral); the paper gives the postures, not the formulas, so it is an inference.

Examples
--------
>>> robot_to_anatomical_deg(0.0, -90.0, 90.0, backrest_deg=90.0)
(90.0, 90.0, 0.0)
>>> anatomical_to_robot_deg(90.0, 90.0, 0.0, backrest_deg=90.0)
(0.0, -90.0, 90.0)
"""

from __future__ import annotations

import numpy as np

POSTURE_BACKREST_DEG = {
    "supine": 180.0,
    "sitting": 90.0,
    "standing": 90.0,
    "reclined": 165.0,  # the heel slide on the bed of Table 6 (backrest 165)
}


def robot_to_anatomical_deg(
    q1_deg: np.ndarray | float,
    q2_deg: np.ndarray | float,
    q3_deg: np.ndarray | float,
    *,
    backrest_deg: float,
) -> tuple:
    """Hip flexion, knee flexion and ankle dorsiflexion (deg) from robot joint angles (deg).

    Parameters
    ----------
    q1_deg, q2_deg, q3_deg : float or ndarray
        Robot joint angles, degrees.
    backrest_deg : float
        Backrest angle, degrees (180 supine, 90 sitting).

    Returns
    -------
    tuple of (hip_flexion_deg, knee_flexion_deg, ankle_dorsiflexion_deg)

    Examples
    --------
    >>> robot_to_anatomical_deg(50.1, -0.3, 68.7, backrest_deg=180.0)
    (50.1, 0.3, -21.299999999999997)
    """
    return (q1_deg + (180.0 - backrest_deg), -q2_deg, q3_deg - 90.0)


def anatomical_to_robot_deg(
    hip_flexion_deg: np.ndarray | float,
    knee_flexion_deg: np.ndarray | float,
    ankle_dorsiflexion_deg: np.ndarray | float,
    *,
    backrest_deg: float,
) -> tuple:
    """Robot joint angles q1, q2, q3 (deg) from anatomical angles (deg); inverse of the above.

    Examples
    --------
    >>> anatomical_to_robot_deg(0.0, 0.0, 0.0, backrest_deg=180.0)
    (0.0, -0.0, 90.0)
    """
    return (hip_flexion_deg - (180.0 - backrest_deg), -knee_flexion_deg,
            ankle_dorsiflexion_deg + 90.0)
