"""Kinematic limits TOML."""

from __future__ import annotations

import pytest

from gonioflow.errors import InputError
from gonioflow.trajectories.limits import KinematicLimits, parse_kinematic_limits


def test_overrides_one_joint_and_keeps_the_defaults():
    lim = parse_kinematic_limits("[limits.ankle]\nvelocity_rad_s = 0.5\njerk_rad_s3 = 10\n"
                                 "[rom.knee]\nmax_deg = 90\n", source="p.toml")
    assert lim.velocity_rad_s.tolist() == [1.5, 1.5, 0.5]
    assert lim.jerk_rad_s3.tolist() == [60.0, 60.0, 10.0]
    assert lim.acceleration_rad_s2.tolist() == [6.0, 6.0, 6.0]
    assert lim.source == "p.toml" and KinematicLimits().source == "gonioflow defaults"


@pytest.mark.parametrize("text, what", [
    ("[limits.hip]\nvelocity_rad_s = 0\n", "must be a finite number > 0, got 0"),
    ("[limits.hip]\nvelocity_rad_s = -1\n", "got -1"),
    ("[limits.hip]\nvelocity_rad_s = inf\n", "got inf"),
    ("[limits.hip]\nvelocity_rad_s = true\n", "got True"),
    ("[limits.elbow]\nvelocity_rad_s = 1\n", "unknown joint"),
    ("[limits.hip]\nspeed = 1\n", "unknown key"),
    ("[velocity]\nhip = 1\n", "unknown table(s) velocity"),
    ("[limits.hip\n", "invalid TOML"),
])
def test_refusals(text, what):
    with pytest.raises(InputError, match=what.replace("(", r"\(").replace(")", r"\)")) as exc:
        parse_kinematic_limits(text, source="l.toml")
    assert str(exc.value).startswith("l.toml: ")
