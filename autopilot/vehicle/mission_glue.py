"""The vehicle's view of the mission library: protocol + store + sequencer behind one object.

:mod:`mission.protocol` and :mod:`mission.sequencer` know no vehicle and speak lat/lon; this
adapter gives the vehicle what it needs — "can AUTO run?", start/resume/pause, the current
target as a local-NED :class:`~autopilot.waypoint_nav.NavRequest`, and the MAVLink messages the
sequencer's events cause (MISSION_ITEM_REACHED, MISSION_CURRENT) — and passes the sequencer's
HomeChanged / MissionFinished events back through callbacks.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import all as mavlink2

from autopilot.messages import VesselState
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vehicle.interfaces import Message
from autopilot.vehicle_config import VehicleConfig
from autopilot.waypoint_nav import NavKind, NavRequest
from mission.items import MissionItem
from mission.protocol import DEFAULT_CAPACITY, MissionProtocol
from mission.sequencer import HomeChanged, MissionFinished, MissionSequencer, SpeedChanged
from mission.storage import MissionStore

MISSION_MODE_IN_MISSION = 1  # MISSION_CURRENT.mission_mode: the vehicle is in AUTO
MISSION_MODE_SUSPENDED = 2  # the vehicle left AUTO; the mission would resume


def make_mission_protocol(state_dir: str | Path, vcfg: VehicleConfig) -> MissionProtocol:
    """Store in ``state_dir/missions`` and a protocol/sequencer configured from ``vcfg``."""
    store = MissionStore(Path(state_dir) / "missions")
    cap = dict(DEFAULT_CAPACITY)
    cap[mavlink2.MAV_MISSION_TYPE_MISSION] = vcfg.mission_capacity + 1  # + home at seq 0
    seq = MissionSequencer(
        home_seq0=store.home_seq0,
        default_acceptance_radius_m=vcfg.navigation.acceptance_radius_m,
        default_loiter_radius_m=vcfg.navigation.loiter_radius_m,
    )
    return MissionProtocol(
        store,
        capacity=cap,
        our_sysid=vcfg.system_id,
        our_compid=vcfg.component_id,
        sequencer=seq,
    )


class MissionGlue:
    """Adapter between :class:`~autopilot.vehicle.vehicle.Vehicle` and the mission library.

    Parameters
    ----------
    protocol
        The mission protocol (its ``sequencer`` runs the stored mission).
    origin
        Local NED origin for lat/lon ↔ metres.
    default_speed
        ``default_speed() -> float``: the vehicle's speed when neither the mission nor a
        DO_CHANGE_SPEED command set one.
    """

    def __init__(
        self,
        protocol: MissionProtocol,
        origin: GeoOrigin,
        default_speed: Callable[[], float],
    ) -> None:
        self.protocol = protocol
        self.origin = origin
        self._default_speed = default_speed
        self._speed_override: float | None = None
        self.on_home_changed: Callable[[float, float], None] | None = None
        self.on_finished: Callable[[str], None] | None = None
        self._queued: list[Message] = []

    @property
    def sequencer(self) -> MissionSequencer:
        return self.protocol.sequencer

    @property
    def store(self) -> MissionStore:
        return self.protocol.store

    # ------------------------------------------------------------------ protocol pass-through
    def handle(self, t_s: float, msg: Message, src_system: int,
               src_component: int) -> list[Message]:
        return self.protocol.handle(t_s, msg, src_system, src_component)

    def tick(self, t_s: float) -> list[Message]:
        out, self._queued = self._queued, []
        return out + self.protocol.tick(t_s)

    def set_current(self, seq: int, reset: bool, t_s: float | None = None) -> int:
        return self.protocol.set_current(seq, reset, t_s)

    def mission_current(self) -> Message:
        return self.protocol.mission_current_message()

    def fence_items(self) -> tuple[int, tuple[MissionItem, ...]]:
        """(checksum, items) of the stored fence plan (the checksum is cached by the store)."""
        t = mavlink2.MAV_MISSION_TYPE_FENCE
        return self.store.checksum(t), self.store.items(t)

    def rally_items(self) -> tuple[int, tuple[MissionItem, ...]]:
        """(checksum, items) of the stored rally plan (MAV_CMD_NAV_RALLY_POINT items)."""
        t = mavlink2.MAV_MISSION_TYPE_RALLY
        return self.store.checksum(t), self.store.items(t)

    # ------------------------------------------------------------------ execution
    def check_runnable(self) -> str | None:
        """Why AUTO cannot run the stored mission, or ``None``."""
        s = self.sequencer
        # A transfer in progress does not matter: the stored (running) mission changes only
        # when an upload completes, atomically, and the sequencer then reloads it.
        if s.state == mavlink2.MISSION_STATE_NO_MISSION or s.total == 0:
            return "no mission loaded"
        return None

    def _events(self, events) -> None:
        for ev in events:
            if isinstance(ev, SpeedChanged):
                self._speed_override = None  # the mission's own speed takes over
            elif isinstance(ev, HomeChanged) and self.on_home_changed is not None:
                self.on_home_changed(ev.lat_deg, ev.lon_deg)
            elif isinstance(ev, MissionFinished) and self.on_finished is not None:
                self.on_finished(ev.reason)
        self._queued.extend(self.protocol.messages_for_events(events))

    def set_home(self, lat_deg: float, lon_deg: float) -> None:
        self.sequencer.set_home(lat_deg, lon_deg)

    def start(self, t_s: float, first: int = 0) -> int:
        """MAV_CMD_MISSION_START from ``first`` (0 or the plan's first seq: the first item).

        A mission under way, or paused by leaving AUTO, goes on from its current item unless
        ``first`` names a later item: ArduPilot's MISSION_START only switches to AUTO, which
        resumes (MIS_RESTART 0), and MAVSDK's start_mission sends it with ``first`` 0 right
        after that switch, so MAVSDK's pause + start would otherwise start over. To start
        over: MISSION_SET_CURRENT."""
        s = self.sequencer
        if first >= len(s.items) or first < 0:
            return mavlink2.MAV_RESULT_DENIED
        named = first > s.first_seq  # a later item asked for: start there
        if not named and s.state in (mavlink2.MISSION_STATE_ACTIVE, mavlink2.MISSION_STATE_PAUSED):
            self.resume(t_s)
            return mavlink2.MAV_RESULT_ACCEPTED
        self._speed_override = None
        self._events(s.start(t_s))
        if named:
            _ok, ev = s.set_current(t_s, first)
            self._events(ev)
        self.protocol.mission_mode = MISSION_MODE_IN_MISSION
        self._queued.append(self.mission_current())
        return mavlink2.MAV_RESULT_ACCEPTED

    def resume(self, t_s: float) -> None:
        self._events(self.sequencer.resume(t_s))
        self.protocol.mission_mode = MISSION_MODE_IN_MISSION
        self._queued.append(self.mission_current())

    def pause(self, t_s: float) -> None:
        self._events(self.sequencer.pause(t_s))
        self.protocol.mission_mode = MISSION_MODE_SUSPENDED
        self._queued.append(self.mission_current())

    def set_speed(self, speed_m_s: float | None) -> None:
        """DO_CHANGE_SPEED as a command (``None``: back to the default)."""
        self._speed_override = speed_m_s

    def update(self, t_s: float, state: VesselState) -> list[Message]:
        """Feed the boat's position to the sequencer; returns the messages it causes."""
        lat, lon = self.origin.to_geodetic(state.x_m, state.y_m)
        events = self.sequencer.update(t_s, lat, lon)
        self._events(events)
        out, self._queued = self._queued, []
        return out

    def note_position(self, state: VesselState) -> None:
        """The boat's position outside AUTO: recorded by the sequencer, nothing advances (a
        mission started or resumed later begins its first leg there)."""
        self.sequencer.note_position(*self.origin.to_geodetic(state.x_m, state.y_m))

    def nav_request(self, t_s: float, state: VesselState) -> NavRequest | None:
        """The sequencer's target as a local-NED request (``None``: nothing to do)."""
        tgt = self.sequencer.target
        if tgt is None:
            return None
        x, y = self.origin.to_ned(tgt.lat_deg, tgt.lon_deg)
        speed = self._speed_override
        if speed is None:
            speed = tgt.speed_m_s if tgt.speed_m_s is not None else self._default_speed()
        if tgt.loiter:
            return NavRequest(
                t_s, NavKind.LOITER, x, y, speed_m_s=speed, radius_m=tgt.loiter_radius_m
            )
        fx = fy = None
        if tgt.origin_lat_deg is not None and tgt.origin_lon_deg is not None:
            fx, fy = self.origin.to_ned(tgt.origin_lat_deg, tgt.origin_lon_deg)
        stop = tgt.command == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH
        return NavRequest(
            t_s, NavKind.GOTO, x, y, fx, fy, speed_m_s=speed, stop_at_target=stop,
            radius_m=tgt.acceptance_radius_m,
        )
