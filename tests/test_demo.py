"""The main job's pieces that can be checked without flying the 2½-minute mission."""

from __future__ import annotations

import itertools
import math

import pytest

from sitl.demo import LEG_M, main, mission_waypoints


def test_mission_is_a_closed_box_of_60_m_legs():
    lat0, lon0 = 31.2, 120.2
    pts = [(lat0, lon0), *mission_waypoints(lat0, lon0)]
    r = 6_378_137.0
    for (la1, lo1), (la2, lo2) in itertools.pairwise(pts):
        dn = math.radians(la2 - la1) * r
        de = math.radians(lo2 - lo1) * r * math.cos(math.radians(lat0))
        assert math.hypot(dn, de) == pytest.approx(LEG_M, abs=0.01)
    assert pts[-1] == pytest.approx(pts[0], abs=1e-12)


@pytest.mark.parametrize("value", ["-5", "0", "nan", "inf"])
def test_bad_timeout_is_refused_with_the_rule(value, capsys):
    with pytest.raises(SystemExit) as info:
        main(["--timeout-s", value])
    assert info.value.code == 2
    assert "--timeout-s must be a positive number of seconds" in capsys.readouterr().err
