"""Telemetry messages pack for every value the vehicle can produce (regression: reverse
thrust made VFR_HUD's uint16 throttle negative and killed the process mid-mission)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from autopilot.messages import VesselState
from autopilot.vehicle.telemetry import vfr_hud


@pytest.mark.parametrize("throttle", [-100, -37, 0, 55, 100, 250])
def test_vfr_hud_packs_for_reverse_and_out_of_range_throttle(throttle):
    s = VesselState(0.0, 0.0, 0.0, 0.3, -1.2, 0.1, 0.0)
    msg = vfr_hud(s, throttle, 3.0)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = msg.pack(mav)
    out = mav.parse_char(buf)
    assert 0 <= out.throttle <= 100
    assert out.throttle == min(100, abs(throttle))
