"""Mode → target: what navigation should do now, from the vehicle's mode and state.

:func:`nav_request` is the vehicle's only output to the controller: a
:class:`~autopilot.waypoint_nav.NavRequest` (stop, manual demand, go to a point, keep station
at a point) in local NED, or in AUTO the mission sequencer's current target.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from autopilot.vehicle.modes import Mode
from autopilot.waypoint_nav import NavKind, NavRequest

if TYPE_CHECKING:
    from autopilot.vehicle.vehicle import Vehicle

MANUAL_INPUT_TIMEOUT_S = 1.0  # RC override / MANUAL_CONTROL older than this → zero demand


def nav_request(v: Vehicle, t_s: float) -> NavRequest:
    """What navigation should do now."""
    state = v.nav
    if not v.armed or state is None:
        return NavRequest(t_s, NavKind.STOP)
    nav = v.vcfg.navigation
    if v.mode is Mode.MANUAL:
        m = v.manual
        if m is None or v.link_now(t_s) - m[0] > MANUAL_INPUT_TIMEOUT_S:
            return NavRequest(t_s, NavKind.STOP)
        return NavRequest(t_s, NavKind.MANUAL, throttle=m[1], steering=m[2])
    if v.mode is Mode.HOLD:
        return NavRequest(t_s, NavKind.STOP)
    if v.mode is Mode.RTL:
        hx, hy = v.rtl_point if v.rtl_point is not None else v.home_ned()
        return NavRequest(t_s, NavKind.GOTO, hx, hy, speed_m_s=v.speed_m_s, stop_at_target=True)
    if v.mode is Mode.LOITER or (v.mode is Mode.GUIDED and v.guided_from is None):
        if v.hold_point is None:
            v.hold_point = (state.x_m, state.y_m)
        x, y = v.hold_point
        return NavRequest(
            t_s, NavKind.LOITER, x, y, speed_m_s=v.speed_m_s, radius_m=nav.loiter_radius_m
        )
    if v.mode is Mode.GUIDED:
        assert v.hold_point is not None and v.guided_from is not None
        x, y = v.hold_point
        fx, fy = v.guided_from
        if math.hypot(x - state.x_m, y - state.y_m) < nav.acceptance_radius_m:
            v.guided_from = None  # arrived: keep station at the target
            return NavRequest(t_s, NavKind.LOITER, x, y, speed_m_s=v.speed_m_s,
                              radius_m=nav.loiter_radius_m)
        return NavRequest(
            t_s, NavKind.GOTO, x, y, fx, fy, speed_m_s=v.speed_m_s, stop_at_target=True,
        )
    # AUTO
    req = v.mission.nav_request(t_s, state)
    if req is None:
        return NavRequest(t_s, NavKind.STOP)
    return req
