"""The MAVLink vehicle: its state, modes, arming and the per-tick step.

Transport-free (messages in → messages out, time passed in), like the mission protocol it
wraps:

* :meth:`Vehicle.handle` takes one received message (with its signature status and whether it
  came from loopback) and returns the replies for the link it came on
  (:mod:`~autopilot.vehicle.dispatch`, :mod:`~autopilot.vehicle.commands`);
* :meth:`Vehicle.step` takes the time, the navigation state and the tick's health report and
  returns what to broadcast on every link (heartbeat, due telemetry
  (:mod:`~autopilot.vehicle.reports`), streamed parameters, mission protocol timeouts,
  failsafe notices (:mod:`~autopilot.vehicle.failsafe`));
* :meth:`Vehicle.nav_request` says what navigation should do now
  (:mod:`~autopilot.vehicle.navigation`).

Nothing here reads a clock or touches a socket; ``autopilot/main.py`` wires it to
:class:`drivers.mavlink_link.LinkSet`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import all as mavlink2

from autopilot.config import ExplorerConfig
from autopilot.gnc import stopping_point_ned_m
from autopilot.messages import ActuatorCommand, VesselState
from autopilot.vehicle import dispatch, navigation, reports
from autopilot.vehicle import telemetry as tm
from autopilot.vehicle.failsafe import (
    LABELS,
    TRACK_STATUS_MAX_AGE_S,
    FailsafeEvent,
    FailsafeInputs,
    Failsafes,
    take_action,
)
from autopilot.vehicle.fence import Geofence
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vehicle.interfaces import HealthReport, Home, Message, MissionPort
from autopilot.vehicle.modes import Mode, allowed_modes_text
from autopilot.vehicle.signing import SigningPolicy
from autopilot.vehicle_config import FailsafeAction
from autopilot.waypoint_nav import NavRequest, NavStatus
from drivers.mavlink_signing import SignatureStatus
from mission.params import ParamProtocol
from mission.statustext import next_text_id, statustext_messages

MAV = mavlink2
# the modes that sail a plan, whose track the off-track alarm watches (LOITER holds a point)
TRACK_MODES = frozenset({Mode.AUTO, Mode.GUIDED, Mode.RTL})

POSITION_STALE_S = 1.0  # a navigation state older than this is "no position"
REJECT_NOTICE_INTERVAL_S = 5.0  # at most one "signing: rejected …" STATUSTEXT per interval

__all__ = ["POSITION_STALE_S", "Home", "Vehicle"]


class Vehicle:
    """One MAVLink vehicle (one system/component).

    Parameters
    ----------
    cfg
        Validated configuration (``vehicle:`` section and the limits used for telemetry).
    mission
        The mission side (:class:`~autopilot.vehicle.interfaces.MissionPort`; in the boat a
        :class:`autopilot.vehicle.mission_glue.MissionGlue`).
    params
        The parameter protocol over the config (``None``: no parameters).
    signing
        The signing policy (enabled follows the link key; see :meth:`set_signing_enabled`).
    on_setup_signing
        Called with ``(key: bytes, initial_timestamp: int)`` for an accepted SETUP_SIGNING.
    uid
        AUTOPILOT_VERSION's uid.
    """

    def __init__(
        self,
        cfg: ExplorerConfig,
        *,
        mission: MissionPort,
        params: ParamProtocol | None = None,
        signing: SigningPolicy | None = None,
        on_setup_signing: Callable[[bytes, int], None] | None = None,
        uid: int = 0,
    ) -> None:
        self.cfg = cfg
        self.vcfg = cfg.vehicle
        self.sysid = self.vcfg.system_id
        self.compid = self.vcfg.component_id
        self.mission = mission
        self.params = params
        self.signing = signing if signing is not None else SigningPolicy(
            loopback_exempt=self.vcfg.signing.loopback_exempt
        )
        self.on_setup_signing = on_setup_signing
        self.uid = uid
        h = self.vcfg.home
        self.origin = GeoOrigin(h.latitude_deg, h.longitude_deg, h.altitude_m)
        self.home = Home(h.latitude_deg, h.longitude_deg, h.altitude_m)
        self.streams = tm.StreamScheduler(self.vcfg.telemetry)
        self.mode = Mode.HOLD
        self.armed = False
        self.failsafes = Failsafes()
        self.speed_m_s = self.vcfg.navigation.cruise_speed_m_s
        self.t_s = 0.0  # the latest time passed in, s
        self._t0: float | None = None
        self._link_t_s: float | None = None  # now on the links' clock, when the caller gave it
        self.nav: VesselState | None = None  # latest navigation state (NED, body velocities)
        self.actuators: ActuatorCommand | None = None  # the tick's latest command
        self.nav_status: NavStatus | None = None
        self.health: HealthReport | None = None  # the tick's latest health inputs
        self.hold_point: tuple[float, float] | None = None  # LOITER / GUIDED target (NED, m)
        self.rtl_point: tuple[float, float] | None = None  # RTL's destination (NED, m)
        self._rally: tuple[tuple[float, float], ...] = ()
        self._rally_crc: int | None = None
        self.guided_from: tuple[float, float] | None = None  # GUIDED leg start (NED, m)
        # (link time: link_now(), throttle, steering)
        self.manual: tuple[float, float, float] | None = None
        self.last_gcs_heartbeat_s: float | None = None
        self._pending: list[Message] = []  # broadcasts produced by handle() (mode changes …)
        self._last_reject_notice = -math.inf
        self._rejected_reported = 0
        self._text_id = 0
        self._home_set_explicitly = False
        self._fence: Geofence = Geofence(())
        self._fence_crc: int | None = None
        self.commands_handled = 0
        mission.on_home_changed = self._on_mission_home
        mission.on_finished = self._on_mission_finished
        mission.set_home(self.home.lat_deg, self.home.lon_deg)

    # ================================================================== mission callbacks
    def _on_mission_home(self, lat_deg: float, lon_deg: float) -> None:
        self.home = Home(lat_deg, lon_deg, self.home.alt_m)
        self._home_set_explicitly = True
        self._pending.append(reports.home_position(self))

    def _on_mission_finished(self, reason: str) -> None:
        self._pending.extend(self.text(MAV.MAV_SEVERITY_INFO, f"Mission finished: {reason}"))
        if self.mode is Mode.AUTO:
            action = FailsafeAction(self.vcfg.failsafe.mission_done_action)
            done = take_action(self, action, "mission finished")
            self._record("mission", True, reason, done)

    def set_home(self, home: Home, explicit: bool) -> None:
        self.home = home
        self._home_set_explicitly = self._home_set_explicitly or explicit
        self.mission.set_home(home.lat_deg, home.lon_deg)

    # ================================================================== helpers
    def configure(self, cfg: ExplorerConfig) -> None:
        """A PARAM_SET changed the config: take the new values."""
        self.cfg = cfg
        self.vcfg = cfg.vehicle
        self.streams.configure(self.vcfg.telemetry)
        self.speed_m_s = min(self.speed_m_s, self.vcfg.navigation.max_speed_m_s)

    def set_signing_enabled(self, enabled: bool) -> None:
        self.signing.enabled = enabled

    def t_boot_s(self) -> float:
        return 0.0 if self._t0 is None else self.t_s - self._t0

    def _clock(self, t_s: float, link_t_s: float | None = None) -> None:
        if self._t0 is None:
            self._t0 = t_s
        self.t_s = t_s
        self._link_t_s = link_t_s

    def link_now(self, t_s: float | None = None) -> float:
        """Now (or at ``t_s`` of the vehicle's clock) on the links' clock: what a station's
        silence is measured on (its HEARTBEAT, its MANUAL_CONTROL). The caller's ``link_t_s``
        when it gave one (a simulation faster than real time: the station lives on the wall
        clock), else the vehicle's time; a ``t_s`` after the last one given adds its
        difference."""
        base = self._link_t_s if self._link_t_s is not None else self.t_s
        return base if t_s is None else base + (t_s - self.t_s)

    @property
    def failsafe_active(self) -> bool:
        """Any failsafe active (HEARTBEAT system status CRITICAL)."""
        return self.failsafes.any_active

    def position_valid(self) -> bool:
        return self.nav is not None and self.t_s - self.nav.t_s <= POSITION_STALE_S

    def text(self, severity: int, text: str) -> list[Message]:
        """STATUSTEXT(s) for ``text``, chunked with an id when longer than 50 bytes."""
        self._text_id = next_text_id(self._text_id)
        return statustext_messages(severity, text, self._text_id)

    def notify(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for the next :meth:`step` broadcast."""
        self._pending.extend(self.text(severity, text))

    def fix(self) -> tm.Fix | None:
        if self.nav is None:
            return None
        lat, lon = self.origin.to_geodetic(self.nav.x_m, self.nav.y_m)
        return tm.Fix(lat, lon, self.origin.alt_m)

    def home_ned(self) -> tuple[float, float]:
        return self.origin.to_ned(self.home.lat_deg, self.home.lon_deg)

    def rally_points(self) -> tuple[tuple[float, float], ...]:
        """The stored rally points in local NED (m), reloaded when the plan's checksum changes;
        items other than MAV_CMD_NAV_RALLY_POINT are not rally points and are left out."""
        crc, items = self.mission.rally_items()
        if crc != self._rally_crc:
            self._rally = tuple(self.origin.to_ned(it.x * 1e-7, it.y * 1e-7) for it in items
                                if it.command == MAV.MAV_CMD_NAV_RALLY_POINT)
            self._rally_crc = crc
        return self._rally

    def rtl_destination(self) -> tuple[float, float]:
        """Where RTL goes: home or the stored rally point nearest the boat, whichever is nearer
        (ArduPilot Rover's rule with RALLY_INCL_HOME = 1), chosen once, when RTL is entered, as
        ArduPilot does; home without a position estimate."""
        home = self.home_ned()
        if self.nav is None:
            return home
        x, y = self.nav.x_m, self.nav.y_m
        return min((home, *self.rally_points()), key=lambda p: math.hypot(p[0] - x, p[1] - y))

    def fence(self) -> Geofence:
        """The stored fence plan as zones (reloaded when the plan's checksum changes)."""
        crc, items = self.mission.fence_items()
        if crc != self._fence_crc:
            self._fence = Geofence.from_items(items, self.origin)
            self._fence_crc = crc
        return self._fence

    def fence_breach(self) -> str | None:
        """Why the position is outside the enforced fence (None: inside, no fence, disabled)."""
        if not self.vcfg.failsafe.fence_enabled or not self.position_valid():
            return None
        fence = self.fence()
        if not fence:
            return None
        assert self.nav is not None
        return fence.breach(self.nav.x_m, self.nav.y_m)

    def heartbeat(self) -> Message:
        return reports.heartbeat(self)

    def sys_status(self) -> Message:
        return reports.sys_status(self)

    def home_position(self) -> Message:
        return reports.home_position(self)

    def build_message(self, msg_id: int, p2: float = 0.0) -> list[Message] | None:
        return reports.build_message(self, msg_id, p2)

    # ================================================================== modes
    def mode_check(self, mode: Mode) -> str | None:
        """Why ``mode`` cannot be entered now, or ``None``."""
        if mode in (Mode.LOITER, Mode.GUIDED, Mode.RTL, Mode.AUTO) and not self.position_valid():
            return f"{mode.name} needs a valid position"
        if mode.moves:
            blocking = self.failsafes.blocks_moving(self.vcfg.failsafe)
            if blocking is not None:
                return f"{mode.name} refused: {LABELS[blocking]} failsafe active"
        if mode is Mode.AUTO:
            why = self.mission.check_runnable()
            if why is not None:
                return f"AUTO: {why}"
        return None

    def set_mode(self, mode: Mode, *, reason: str = "") -> str | None:
        """Enter ``mode``; returns why not (and changes nothing) when refused."""
        why = self.mode_check(mode)
        if why is not None:
            return why
        if mode is self.mode:
            return None
        prev = self.mode
        self.mode = mode
        if mode in (Mode.LOITER, Mode.GUIDED) and self.nav is not None:
            # hold where the boat stops, not where it was when the mode changed: a boat under
            # way would otherwise turn round and come back (ArduPilot Rover's stopping point)
            n, nc = self.nav, self.vcfg.navigation
            self.hold_point = stopping_point_ned_m(n.x_m, n.y_m, n.psi_rad, n.u_m_s, n.v_m_s,
                                                   nc.stop_decel_m_s2, nc.stop_min_speed_m_s)
            self.guided_from = None
        if mode is Mode.RTL:
            self.rtl_point = self.rtl_destination()
        if mode is Mode.AUTO:
            self.mission.resume(self.t_s)
        elif prev is Mode.AUTO:
            self.mission.pause(self.t_s)
        if mode is not Mode.MANUAL:
            self.manual = None
        self._pending.append(self.heartbeat())
        note = f" ({reason})" if reason else ""
        self._pending.extend(self.text(MAV.MAV_SEVERITY_INFO, f"Mode {mode.name}{note}"))
        return None

    def mode_result(self, mode: Mode | None, requested: str) -> tuple[int, list[Message]]:
        """(MAV_RESULT, STATUSTEXT) of a station's request to enter ``mode``."""
        if mode is None:
            return MAV.MAV_RESULT_DENIED, self.text(
                MAV.MAV_SEVERITY_WARNING,
                f"Unknown mode {requested}; allowed {allowed_modes_text()}",
            )
        why = self.set_mode(mode)
        if why is not None:
            return MAV.MAV_RESULT_DENIED, self.text(MAV.MAV_SEVERITY_WARNING, why)
        return MAV.MAV_RESULT_ACCEPTED, []

    # ================================================================== arming
    def arming_checks(self, mode: Mode | None = None) -> str | None:
        """Why the boat cannot be armed now, or ``None``."""
        mode = self.mode if mode is None else mode
        if not self.position_valid():
            return "Arm: no valid position"
        active = self.failsafes.active_names()
        if active:
            return f"Arm: {LABELS[active[0]]} failsafe active"
        why = self._estimator_not_ready()
        if why is not None:
            return f"Arm: estimator not ready: {why}"
        breach = self.fence_breach()
        if breach is not None:
            return f"Arm: fence: {breach}"
        if mode is Mode.AUTO:
            why = self.mission.check_runnable()
            if why is not None:
                return f"Arm: AUTO needs a mission: {why}"
        return None

    def _estimator_not_ready(self) -> str | None:
        """Why the navigation filter is not fit to arm on: not initialised, or a sensor not fused
        within its timeout. A single rejected innovation is not a reason (in the default sea the
        filter rejects one GNSS fix in eight: docs/mavlink.md, "Failsafes")."""
        est = self.health.estimator if self.health is not None else None
        if est is None:
            return None
        hc = self.cfg.estimator.health
        if not est.initialised:
            return est.reason
        for name, since, limit in (("GNSS position", est.time_since_gnss_s, hc.gnss_timeout_s),
                                   ("heading", est.time_since_heading_s, hc.heading_timeout_s),
                                   ("yaw rate", est.time_since_yaw_rate_s,
                                    hc.yaw_rate_timeout_s)):
            if since > limit:
                return f"no {name} fused for {since:.1f} s"
        return None

    def arm(self, force: bool = False) -> str | None:
        if self.armed:
            return None
        if not force:
            why = self.arming_checks()
            if why is not None:
                return why
        self.armed = True
        fix = self.fix()
        if not self._home_set_explicitly and fix is not None:
            # ArduPilot: home is where the boat was armed, unless a station set it.
            self.set_home(Home(fix.lat_deg, fix.lon_deg, fix.alt_m), explicit=False)
            self._pending.append(self.home_position())
        self._pending.append(self.heartbeat())
        self._pending.extend(
            self.text(MAV.MAV_SEVERITY_INFO, "Armed" + (" (forced)" if force else ""))
        )
        return None

    def disarm(self, reason: str = "") -> None:
        if not self.armed:
            return
        self.armed = False
        self._pending.append(self.heartbeat())
        note = f" ({reason})" if reason else ""
        self._pending.extend(self.text(MAV.MAV_SEVERITY_INFO, f"Disarmed{note}"))

    # ================================================================== receive
    def handle(
        self,
        t_s: float,
        msg: Message,
        *,
        signature: SignatureStatus = SignatureStatus.UNSIGNED,
        loopback: bool = False,
        link: str = "",
        link_t_s: float | None = None,
    ) -> list[Message]:
        """Replies to one received message (for the link it came on). ``link_t_s``: its
        arrival on the links' clock, when that is not ``t_s``'s (:meth:`link_now`)."""
        self._clock(t_s, link_t_s)
        return dispatch.handle_message(self, t_s, msg, signature, loopback, link)

    # ================================================================== guided targets
    def guided_goto(self, lat_deg: float, lon_deg: float) -> list[Message]:
        """A GUIDED target; returns the refusal (STATUSTEXT) or ``[]`` when taken."""
        if self.mode is not Mode.GUIDED:
            return self.text(MAV.MAV_SEVERITY_WARNING, "Guided target ignored: not in GUIDED")
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg) and abs(lat_deg) <= 90
                and abs(lon_deg) <= 180):
            return self.text(MAV.MAV_SEVERITY_WARNING, "Guided target: bad lat/lon")
        self.guided_from = (self.nav.x_m, self.nav.y_m) if self.nav is not None else None
        self.hold_point = self.origin.to_ned(lat_deg, lon_deg)
        return []

    _guided_goto = guided_goto  # the name tests and scripts used before the split

    # ================================================================== step
    def step(
        self,
        t_s: float,
        nav: VesselState | None,
        actuators: ActuatorCommand | None = None,
        nav_status: NavStatus | None = None,
        health: HealthReport | None = None,
        link_t_s: float | None = None,
    ) -> list[Message]:
        """Advance to ``t_s`` with the latest navigation state and the tick's health inputs;
        returns the broadcasts. ``link_t_s``: now on the links' clock (:meth:`link_now`)."""
        self._clock(t_s, link_t_s)
        if nav is not None:
            self.nav = nav
        self.actuators = actuators
        if nav_status is not None:
            self.nav_status = nav_status
        if health is not None:
            self.health = health
        out, self._pending = self._pending, []
        out.extend(self._failsafe(t_s))
        if self.position_valid():
            assert self.nav is not None
            if self.mode is Mode.AUTO:
                out.extend(self.mission.update(t_s, self.nav))
            else:  # where a later start begins its first leg (the passed-line rule needs it)
                self.mission.note_position(self.nav)
        out.extend(self.mission.tick(t_s))
        if self.params is not None:
            out.extend(self.params.tick(t_s))
        for mid in self.streams.due(t_s):
            out.extend(self.build_message(mid) or [])
        out.extend(self._reject_notice(t_s))
        return out

    def _record(self, name: str, active: bool, reason: str, action: str) -> None:
        self.failsafes.record(FailsafeEvent(self.t_s, name, active, reason, action,
                                            self.mode.name))

    def _failsafe(self, t_s: float) -> list[Message]:
        fs = self.vcfg.failsafe
        h = self.health
        inputs = FailsafeInputs(
            t_s=t_s, armed=self.armed, last_gcs_heartbeat_s=self.last_gcs_heartbeat_s,
            link_t_s=self.link_now(),
            drives=h.drives if h is not None else None,
            estimator=h.estimator if h is not None else None,
            fence_breach=self.fence_breach(),
            cross_track_m=self._path_cross_track(t_s),
        )
        out: list[Message] = []
        for tr in self.failsafes.evaluate(fs, inputs):
            label = LABELS[tr.name]
            if tr.active:
                out.extend(self.text(MAV.MAV_SEVERITY_CRITICAL,
                                     f"{label} failsafe: {tr.reason}"))
                done = take_action(self, self.failsafes.action(tr.name, fs),
                                   f"{label} failsafe", moving_only=tr.name == "estimator")
            else:
                out.extend(self.text(MAV.MAV_SEVERITY_INFO, f"{label} failsafe cleared"))
                done = "cleared"
            self._record(tr.name, tr.active, tr.reason, done)
            out.extend(self._pending)
            self._pending = []
        return out

    def _path_cross_track(self, t_s: float) -> float | None:
        """The boat's distance from the path it sails, for the off-track alarm: from this
        tick's controller status, in the modes that sail a plan; None otherwise."""
        ns = self.nav_status
        if ns is None or self.mode not in TRACK_MODES:
            return None
        if t_s - ns.t_s > TRACK_STATUS_MAX_AGE_S + 1e-9:
            return None
        return ns.path_cross_track_m

    def _reject_notice(self, t_s: float) -> list[Message]:
        total = self.signing.rejected_total
        if total == self._rejected_reported:
            return []
        if t_s - self._last_reject_notice < REJECT_NOTICE_INTERVAL_S:
            return []
        self._last_reject_notice = t_s
        n = total - self._rejected_reported
        self._rejected_reported = total
        return self.text(MAV.MAV_SEVERITY_WARNING, f"Signing: rejected {n} message(s)")

    # ================================================================== navigation
    def nav_request(self, t_s: float) -> NavRequest:
        """What navigation should do now (:func:`autopilot.vehicle.navigation.nav_request`)."""
        return navigation.nav_request(self, t_s)
