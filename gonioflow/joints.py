"""The three joints gonioflow follows, and the names of their anatomical angle columns.

Clinical signs: hip flexion, knee flexion and ankle dorsiflexion are positive (knee extension
beyond straight and ankle plantarflexion are negative).

Examples
--------
>>> [ANGLE_COLUMNS[j] for j in JOINTS]
['hip_flexion_deg', 'knee_flexion_deg', 'ankle_dorsiflexion_deg']
"""

from __future__ import annotations

JOINTS = ("hip", "knee", "ankle")

ANGLE_COLUMNS = {
    "hip": "hip_flexion_deg",
    "knee": "knee_flexion_deg",
    "ankle": "ankle_dorsiflexion_deg",
}

#: The clinical angle of each joint in words, as reports and advice name it ("knee flexion").
CLINICAL_NAMES = {j: c.removesuffix("_deg").replace("_", " ") for j, c in ANGLE_COLUMNS.items()}

#: The Angles CSV column of a joint's twin-axis second axis (hip abduction, knee varus, ankle
#: inversion as the sensor reads them, crosstalk included), where it is calibrated.
SECOND_AXIS_COLUMNS = {joint: f"{joint}_second_axis_deg" for joint in JOINTS}
