"""Guidance: mission items → a reference the RDO-MPC (or the LOS + PID fallback) can follow.

See docs/guidance.md. Public entry point: :class:`Guidance` (``update(t_s, nav, request,
mission) -> GuidanceOutput``).
"""

from autopilot.guidance.config import GuidanceConfig, load_guidance_config
from autopilot.guidance.guidance import (
    Guidance,
    GuidanceMode,
    GuidanceOutput,
    GuidanceRequest,
    GuidanceStatus,
    LocalFrame,
    MissionView,
    Replanned,
    StationKeepingStarted,
    nearest_rally,
    upcoming_waypoints,
)
from autopilot.guidance.plan import Plan, PlanWaypoint, StartState, build_plan
from autopilot.guidance.turning import TurnTable, steady_turn

__all__ = [
    "Guidance",
    "GuidanceConfig",
    "GuidanceMode",
    "GuidanceOutput",
    "GuidanceRequest",
    "GuidanceStatus",
    "LocalFrame",
    "MissionView",
    "Plan",
    "PlanWaypoint",
    "Replanned",
    "StartState",
    "StationKeepingStarted",
    "TurnTable",
    "build_plan",
    "load_guidance_config",
    "nearest_rally",
    "steady_turn",
    "upcoming_waypoints",
]
