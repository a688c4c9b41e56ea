"""``usv-demo``: the whole system as separate processes, and a ground station that flies a mission.

::

    usv-demo [--controller {rdo-mpc,los-pid}] [--cruise U] [--speedup K] [--report DIR]
             [--json FILE] [--seed N] [--calm | --no-waves] [--timeout-s S]
             [--controller-config FILE] [--guidance-config FILE]
             [--inprocess [--nav truth] [--current truth] [--wave-preview]
                          [--flight-log FILE]]
    usv-demo --serve [--serve-port PORT] [--controller ...] [--speedup K] [--seed N]
                     [--calm | --no-waves]
    usv-demo --bus socketcan:vcan0 [...]     # on SocketCAN instead of a local gateway

Starts the local CAN gateway, the plant (``usv-sitl run``) and the autopilot
(``usv-autopilot --can config/can_sitl.yaml``) as separate processes on 127.0.0.1
(:class:`sitl.launch.SitlSystem`), then acts as a ground station with pymavlink, exactly as
QGroundControl would: uploads a demonstration mission of six waypoints near the
configured home, arms, sets the cruise speed (``--cruise``: MAV_CMD_DO_CHANGE_SPEED), switches
to AUTO, follows MISSION_ITEM_REACHED to the last waypoint,
stops everything (SIGINT; each process exits 0) and writes a report into ``--report DIR`` (a
fresh ``runs/demo-YYYYmmdd-HHMMSS`` by default):

* ``path.png``: the true path (the plant's ground truth) over the mission, and the cross-track
  error over simulated time;
* ``arrivals.csv``: per waypoint, the simulated time it was reached;
* ``summary.json``: ``waypoints_total``, ``waypoints_reached``, ``rms_cross_track_m``,
  ``max_cross_track_m``, ``worst_turn_overshoot_m``, ``sim_time_s``, ``controller``,
  ``cruise_m_s``, ``rms_path_error_m``, ``max_path_error_m`` (``--json FILE`` writes the same;
  cross-track is the true position's signed distance from the line of the mission leg being
  flown, which starts when the previous waypoint is reached, still before its corner; the path
  error is its distance from the nearest point of the path around it, the leg being flown or
  the legs either side, without that switch: :func:`path_error`; overshoot the largest
  excursion to the outside of a turn while the boat joins the next leg);
* ``flight.tlog`` (the autopilot's MAVLink log), ``autopilot.log`` and ``sitl.log`` (candump
  logs of the bus from either end), ``truth.csv``, and each process's stderr.

Everything runs on the plant's clock, ``--speedup`` times faster than real time. Exit status 0:
the mission was flown to its end and every process stopped cleanly. ``--controller`` chooses
the autopilot's mission controller (default the config's: ``rdo-mpc``, guidance + the RDO-MPC;
``los-pid`` is the LOS + PID fallback); ``--controller-config`` / ``--guidance-config`` give
it other controller sets / guidance and MPC options (the autopilot's own flags).

``--inprocess`` runs the same autopilot (its ``VehicleRunner`` and tick, CAN codecs, navigation
filter, mission protocol) against the plant on a virtual CAN bus in this one process, in
lockstep on the plant's clock (deterministic, as fast as the CPU allows, no ``--speedup``): the
mission is uploaded and started through the vehicle's own MAVLink handler. The report is the
same (the tlog and the autopilot's side of the bus as candump). Three diagnostics exist only
there, because they read the plant: ``--nav truth`` (the controller on the true state),
``--current truth`` (the plant's true water current in its estimate, for the current-aware MPC)
and ``--wave-preview`` (the MPC told the plant's true future wave loads,
``sitl/wave_forecast.py``).

``--serve`` brings the same system up without the demonstration client, the autopilot sending to
a ground station at udp 127.0.0.1:14550 (QGroundControl, MAVProxy, MAVSDK connect there; another
port with ``--serve-port``), and waits for SIGINT.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import json
import math
import re
import signal
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

from pymavlink import mavutil

from autopilot.config import ConfigError, load_config
from autopilot.gnc import segment_distance_m
from autopilot.main import add_mission_config_arguments
from autopilot.mission_mpc import load_mission_configs
from autopilot.vehicle.geo import GeoOrigin
from drivers.can_bus import BusConfigError, parse_bus_spec
from sitl.environment import EnvironmentToggles
from sitl.launch import SitlSystem

ROVER_AUTO = 10  # ArduPilot Rover custom mode numbers (docs/mavlink.md)
MAX_SPEEDUP = 20.0
# The demonstration mission, metres north/east of home: a 6-waypoint zigzag survey, legs of
# 100 m, five turns of 60° alternating port and starboard. Turns up to 75° let the sequencer count
# a waypoint passed at its perpendicular line, so guidance rounds them at the turn radius of the
# cruise speed (43 m at 3 m/s; at 4 m/s the 100 m legs shrink the fillet to 82 m, 3.5 m/s):
# sharper corners must be passed within the acceptance radius, i.e. slowly or with a stop
# (config/guidance.yaml, path). About 600 m: 5 min at 2 m/s, 2½ at 4 m/s.
MISSION_NE_M = ((100.0, 0.0), (150.0, 86.6), (250.0, 86.6), (300.0, 0.0), (400.0, 0.0),
                (450.0, 86.6))
ACCEPT_RADIUS_M = 8.0  # param2 of each item
CONTROLLERS = ("rdo-mpc", "los-pid")
NAV_SOURCES = ("filter", "truth")  # --nav: what the controller navigates on (--inprocess)
CURRENT_SOURCES = ("filter", "truth")  # --current: the water current in its estimate


# =============================================================================== ground station
class Station:
    """A pymavlink ground station (sysid 255) that keeps its heartbeat going."""

    def __init__(self, port: int) -> None:
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                            source_component=190, dialect="ardupilotmega")
        self._last_beat = 0.0
        self.last_boot_ms = 0  # the autopilot's time_boot_ms seen last (its sim-time clock)

    def wait_heartbeat(self, timeout_s: float) -> None:
        """Until the autopilot's HEARTBEAT arrives (it answers once its clock runs), and not
        one in MAV_STATE_BOOT (still preparing: autopilot/startup_beacon.py)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            hb = self.recv(["HEARTBEAT"], timeout_s=0.5)
            if hb is not None and hb.system_status != mavutil.mavlink.MAV_STATE_BOOT:
                return
        raise RuntimeError(f"no HEARTBEAT from the autopilot within {timeout_s:g} s")

    def beat(self) -> None:
        now = time.monotonic()
        # 1 Hz, as QGroundControl and MAVSDK beat: the vehicle counts a station's silence on
        # the wall clock, whatever the plant's speed-up (it beat at 10 Hz while the GCS
        # failsafe counted on the plant's clock)
        if now - self._last_beat >= 1.0:
            self._last_beat = now
            self.m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                      mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, types: list[str], timeout_s: float = 0.2):
        self.beat()
        msg = self.m.recv_match(type=[*types, "GLOBAL_POSITION_INT"], blocking=True,
                                timeout=timeout_s)
        if msg is not None and msg.get_type() == "GLOBAL_POSITION_INT":
            self.last_boot_ms = max(self.last_boot_ms, int(msg.time_boot_ms))
            if "GLOBAL_POSITION_INT" not in types:
                return None
        return msg

    def command(self, cmd: int, *params: float, timeout_s: float = 5.0) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            a = self.recv(["COMMAND_ACK"])
            if a is not None and a.command == cmd:
                return int(a.result)
        return None

    def upload(self, items: list[tuple[float, float]], home: tuple[float, float, float],
               timeout_s: float = 30.0) -> None:
        """MISSION_COUNT → MISSION_REQUEST_INT → MISSION_ITEM_INT … → MISSION_ACK."""
        mav = self.m.mav
        end = time.monotonic() + timeout_s
        asked = False
        last_count = -math.inf
        while time.monotonic() < end:
            if not asked and time.monotonic() - last_count > 2.0:  # (re)start the transfer
                mav.mission_count_send(1, 1, len(items) + 1,
                                       mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
                last_count = time.monotonic()
            msg = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])
            if msg is None:
                continue
            asked = True
            if msg.get_type() == "MISSION_ACK":
                if msg.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
                    raise RuntimeError(f"mission rejected: result {msg.type}")
                return
            seq = msg.seq
            if seq == 0:  # home (ArduPilot convention)
                (lat, lon, alt), frame = home, mavutil.mavlink.MAV_FRAME_GLOBAL_INT
            else:
                (lat, lon), alt = items[seq - 1], 0.0
                frame = mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            mav.mission_item_int_send(
                1, 1, seq, frame, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0,
                ACCEPT_RADIUS_M, 0.0, float("nan"), round(lat * 1e7), round(lon * 1e7), alt,
                mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
        raise RuntimeError("mission upload timed out")

    def close(self) -> None:
        self.m.close()


def fly(station: Station, system: SitlSystem, timeout_s: float, cruise_m_s: float | None = None,
        log=print) -> tuple[dict[int, float], float, bool]:
    """Upload, arm, AUTO, follow to the end.

    Returns ({seq: simulation time reached}, simulation time AUTO started, completed).
    """
    cfg = load_config()
    h = cfg.vehicle.home
    origin = GeoOrigin(h.latitude_deg, h.longitude_deg)
    wps = [origin.to_geodetic(n, e) for n, e in MISSION_NE_M]
    station.wait_heartbeat(60.0)
    station.upload(wps, (h.latitude_deg, h.longitude_deg, h.altitude_m))
    log(f"usv-demo: mission of {len(wps)} waypoints accepted")
    deadline = time.monotonic() + 90.0  # the filter converges on the CAN sensors first
    while station.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) != 0:
        if time.monotonic() > deadline:
            raise RuntimeError("arming refused for 90 s")
        time.sleep(0.2)
    log("usv-demo: armed")
    if cruise_m_s is not None:
        rc = station.command(mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED, 1.0, cruise_m_s, -1.0)
        if rc != 0:
            raise RuntimeError(f"DO_CHANGE_SPEED {cruise_m_s:g} m/s refused (result {rc})")
        log(f"usv-demo: cruise speed {cruise_m_s:g} m/s")
    rc = station.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                         mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ROVER_AUTO)
    if rc != 0:
        raise RuntimeError(f"AUTO refused (result {rc})")
    t0_sim = system.clock_start_s() or 0.0
    t_auto = t0_sim + station.last_boot_ms * 1e-3
    log(f"usv-demo: AUTO at sim t = {t_auto:.1f} s — flying the mission")
    reached: dict[int, float] = {}
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        msg = station.recv(["MISSION_ITEM_REACHED", "STATUSTEXT"])
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            log(f"usv-demo: autopilot says: {msg.text}")
        elif msg.seq not in reached:
            t = t0_sim + station.last_boot_ms * 1e-3
            reached[msg.seq] = t
            log(f"usv-demo: sim t = {t:6.1f} s  reached waypoint {msg.seq}")
            if msg.seq == len(wps):
                return reached, t_auto, True
    return reached, t_auto, False


# =============================================================================== in-process
class _WallOfSteps:
    """A wall clock for :class:`~sitl.inprocess.InProcessCanPlant` that moves one plant step
    per call of :meth:`tick`: the plant then advances exactly one step per loop (lockstep)."""

    def __init__(self, step_s: float) -> None:
        self.t = 0.0
        self.step_s = step_s

    def __call__(self) -> float:
        return self.t

    def tick(self) -> None:
        self.t += self.step_s


def _gcs_message(msg, src=(255, 190)):
    """Pack and decode like a link (so the vehicle sees a real message with its source)."""
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    m = mav2.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    out = m.decode(bytearray(msg.pack(m)))
    return out


def check_wave_preview_controller(controller: str | None, cfg) -> None:
    """``--wave-preview`` tells the RDO-MPC the waves: the controller that flies (``controller``,
    else the config's) must be it. Raises ``ValueError`` saying which flies and what to give."""
    flies = controller or cfg.vehicle.navigation.controller
    if flies != "rdo-mpc":
        where = "" if controller else "the config's is "
        raise ValueError(f"--wave-preview needs the rdo-mpc controller; {where}{flies} "
                         "(give --controller rdo-mpc)")


def check_current_truth_controller(controller: str | None, cfg, controller_cfg=None) -> None:
    """``--current truth`` gives the current to the RDO-MPC's current-aware model: the controller
    that flies must be the RDO-MPC, on a controller set with ``ours.composite.current_aware:
    true`` (``controller_cfg``, else the shipped one, which has it off). Raises ``ValueError``
    saying which is missing and what to give."""
    from autopilot.control.params import load_controller_config

    flies = controller or cfg.vehicle.navigation.controller
    if flies != "rdo-mpc":
        where = "" if controller else "the config's is "
        raise ValueError(f"--current truth needs the rdo-mpc controller; {where}{flies} "
                         "(give --controller rdo-mpc)")
    ccfg = controller_cfg or load_controller_config()
    if not ccfg.ours.composite.current_aware:
        raise ValueError("--current truth needs the current-aware RDO-MPC, which would ignore "
                         "it otherwise: give --controller-config with "
                         "ours.composite.current_aware: true (the shipped set has it false)")


def run_inprocess(run_dir: Path, *, controller: str | None = None,
                  cruise_m_s: float | None = None, seed: int = 1, calm: bool = False,
                  no_waves: bool = False,
                  sim_limit_s: float = 1500.0, mission_ne_m=None, loiter_s: float | None = None,
                  loiter_after_s: float = 0.0, loiter_from_auto_s: float = 0.0,
                  guided_to_ne_m: tuple[float, float] | None = None,
                  nav: str = "filter", flight_log: Path | None = None,
                  wave_preview: bool = False, current: str = "filter",
                  controller_config: Path | None = None, guidance_config: Path | None = None,
                  log=print) -> tuple[dict, bool]:
    """The demonstration in one process, in lockstep (see the module docstring).

    With ``loiter_s`` there is no mission: the station arms and switches to LOITER where the
    boat is, and the summary gives the true distance from that point over ``loiter_s`` of
    simulated time (p95, max, and p95 after the first 60 s). With ``loiter_after_s`` the boat
    first drifts that long, disarmed, in the environment (so LOITER begins with the filter
    settled and the boat moving with the water, as when an operator switches to it later).
    With ``loiter_from_auto_s`` the boat first flies the mission in AUTO that long (at
    ``cruise_m_s``) and LOITER begins under way: the vehicle holds its stopping point, and the
    distances are from where the boat, braking, was meant to stop (the true position at the
    switch plus the hold point's offset from the estimate there).

    With ``guided_to_ne_m`` (north, east of home, m) and ``loiter_s`` there is no mission
    either: the station arms, switches to GUIDED and sends the point with
    SET_POSITION_TARGET_GLOBAL_INT, as a ground station's "go here" does. Once the estimate is
    within the acceptance radius (the vehicle's arrival) the summary gives the true distance
    from the point over the next ``loiter_s`` (p95, max, mean, the max over the first 40 s and
    the p95 after the first 60 s); no arrival within ``sim_limit_s`` is a ``RuntimeError``.

    ``flight_log``: the autopilot also writes its onboard flight log there (one row per tick:
    estimate, reference, demand, allocation, QP, d̂; ``usv-autopilot --flight-log``, read back
    by ``usv-sim plot-log``); it must not exist yet.

    ``nav="truth"`` (a diagnostic, not the product): the navigation filter runs as always, but
    once its position is valid the controller is given the plant's true pose and velocity
    instead of the estimate — the same system with perfect navigation, to tell what the
    estimate costs.

    ``wave_preview=True`` (a diagnostic, the mission only, the RDO-MPC only): while tracking,
    the MPC is told the plant's true wave loads over its horizon
    (:class:`sitl.wave_forecast.WaveLoadForecast`), what a perfect wave predictor would give
    it; the summary records ``wave_preview``.

    ``current="truth"`` (a diagnostic, the RDO-MPC's current-aware model,
    config/controller.yaml ``ours.composite.current_aware``): the estimate given to the
    controller carries the plant's true water current, which the navigation filter does not
    estimate (config/explorer.yaml ``estimator.estimate_current``); the summary records it.

    ``controller_config`` / ``guidance_config``: the autopilot's ``--controller-config`` /
    ``--guidance-config`` (default the shipped files); the summary records them and the RDO-MPC's
    prediction (``mpc_prediction``).

    Returns (summary, completed). The mission is ``mission_ne_m`` (default the demonstration's)
    metres north/east of home; the report (``path.png``, ``arrivals.csv``, ``summary.json``,
    ``flight.tlog``, ``autopilot.log`` candump, ``truth.csv``) is written into ``run_dir``.
    """
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    from autopilot.estimation import NavigationFilter
    from autopilot.main import VehicleRunner
    from autopilot.main import build_parser as ap_parser
    from sitl.inprocess import InProcessCanPlant
    from sitl.plant_process import TruthCsv

    if not (isinstance(loiter_after_s, float | int) and math.isfinite(loiter_after_s)
            and loiter_after_s >= 0.0):
        raise ValueError("loiter_after_s must be a finite number of seconds >= 0, "
                         f"got {loiter_after_s!r}")
    if not (isinstance(loiter_from_auto_s, float | int) and math.isfinite(loiter_from_auto_s)
            and loiter_from_auto_s >= 0.0):
        raise ValueError("loiter_from_auto_s must be a finite number of seconds >= 0, "
                         f"got {loiter_from_auto_s!r}")
    if nav not in NAV_SOURCES:
        raise ValueError(f"nav must be one of {NAV_SOURCES}, got {nav!r}")
    if current not in CURRENT_SOURCES:
        raise ValueError(f"current must be one of {CURRENT_SOURCES}, got {current!r}")
    try:
        ccfg, _ = load_mission_configs(controller_config, guidance_config)
    except ConfigError as exc:
        raise ValueError(str(exc)) from None
    if current == "truth":
        check_current_truth_controller(controller, load_config(), ccfg)
    if calm and no_waves:
        raise ValueError("calm and no_waves exclude each other (calm has no waves either)")
    if loiter_from_auto_s > 0.0 and (loiter_s is None or loiter_after_s > 0.0):
        raise ValueError("loiter_from_auto_s needs loiter_s and excludes loiter_after_s")
    if not isinstance(wave_preview, bool):
        raise ValueError(f"wave_preview must be True or False, got {wave_preview!r}")
    if wave_preview and (loiter_s is not None or guided_to_ne_m is not None):
        raise ValueError("wave_preview is for the mission: it excludes loiter_s and "
                         "guided_to_ne_m")
    if guided_to_ne_m is not None:
        guided_to_ne_m = check_guided_target(guided_to_ne_m)
        if loiter_s is None or loiter_after_s > 0.0 or loiter_from_auto_s > 0.0:
            raise ValueError("guided_to_ne_m needs loiter_s (the hold after arrival) and "
                             "excludes loiter_after_s and loiter_from_auto_s")
    cfg = load_config()
    if wave_preview:
        check_wave_preview_controller(controller, cfg)
    pts = tuple(mission_ne_m) if mission_ne_m is not None else MISSION_NE_M
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    h = cfg.vehicle.home
    origin = GeoOrigin(h.latitude_deg, h.longitude_deg, h.altitude_m)
    argv = ["--mavlink", "udpin:127.0.0.1:0", "--state-dir", str(run_dir / "state"),
            "--tlog", str(run_dir / "flight.tlog")]
    if controller is not None:
        argv += ["--controller", controller]
    if flight_log is not None:
        argv += ["--flight-log", str(flight_log)]
    if controller_config is not None:
        argv += ["--controller-config", str(controller_config)]
    if guidance_config is not None:
        argv += ["--guidance-config", str(guidance_config)]
    args = ap_parser().parse_args(argv)
    io = InProcessCanPlant(cfg, seed=seed, env_enabled=not calm,
                           toggles=EnvironmentToggles(waves=False) if no_waves else None,
                           candump=run_dir / "autopilot.log", wall=_WallOfSteps(0.05))
    wall = io._wall
    assert isinstance(wall, _WallOfSteps)
    wall.step_s = io.node.step_s
    lines: list[str] = []
    nav_filter = _LastEstimate(
        NavigationFilter(cfg, origin),
        truth=(lambda: io.node.plant.state) if nav == "truth" else None,
        current=((lambda: io.node.plant.environment.current_velocity_ned_m_s)
                 if current == "truth" else None))
    runner = VehicleRunner(args, io=io, log=lines.append, estimator=nav_filter)
    truth = TruthCsv(run_dir / "truth.csv", origin)
    ap = runner.autopilot
    name = ap.controller.name
    if wave_preview:
        from sitl.wave_forecast import WaveLoadForecast

        ap.controller.disturbance_forecast = WaveLoadForecast(io.node.plant,
                                                              ap.controller.hull)
    mpc = getattr(ap.controller, "mpc", None)  # the RDO-MPC (the LOS + PID has none)
    run_setup = {  # every summary records what the autopilot ran on
        "current": current,
        "controller_config": None if controller_config is None else str(controller_config),
        "guidance_config": None if guidance_config is None else str(guidance_config),
        "mpc_prediction": None if mpc is None else mpc.prediction,
    }
    reached: dict[int, float] = {}
    t_auto = 0.0
    completed = False

    def say(msg) -> list:
        t = io.now() or 0.0
        return ap.handle(t, _gcs_message(msg), link="gcs")

    to_plan: list[float] = []  # the true position's distance from guidance's plan (rdo-mpc)

    def step() -> None:
        wall.tick()
        runner.step_once()
        truth.write(io.node)
        out = runner.last_output
        g = getattr(ap.controller, "guidance", None)
        if out is not None and g is not None and t_auto > 0.0 and g.plan is not None:
            st = getattr(ap.controller, "last_guidance", None)
            if st is not None and st.phase == "path":
                ps = io.node.plant.state
                to_plan.append(g.plan.nearest_s(ps.x_m, ps.y_m, st.s_m - 60.0, st.s_m + 20.0)[1])
        if out is not None:
            for m in out.mavlink:
                if m.get_type() == "MISSION_ITEM_REACHED" and m.seq not in reached \
                        and t_auto > 0.0:
                    reached[m.seq] = out.t_s
                    log(f"usv-demo: sim t = {out.t_s:6.1f} s  reached waypoint {m.seq}")
                elif m.get_type() == "STATUSTEXT":
                    log(f"usv-demo: autopilot says: {m.text}")
            runner.last_output = None

    try:
        while io.now() is None:  # the plant's first System Time
            step()
        if guided_to_ne_m is not None:
            return _guided(run_dir, io, say, step, truth, name, seed, calm, loiter_s,
                           guided_to_ne_m, origin, cfg.vehicle.navigation.acceptance_radius_m,
                           sim_limit_s, log, nav_filter, setup=run_setup), True
        if loiter_s is not None and loiter_from_auto_s == 0.0:
            t_drift = io.node.t_s + loiter_after_s
            while io.node.t_s < t_drift - 1e-9:
                step()
            return _loiter(run_dir, io, say, step, truth, name, seed, calm, loiter_s, log,
                           nav_filter, loiter_after_s, vehicle=ap.vehicle,
                           setup=run_setup), True
        # upload: MISSION_COUNT → MISSION_REQUEST_INT … → MISSION_ACK
        n = len(pts) + 1
        replies = say(mav2.MAVLink_mission_count_message(1, 1, n, 0))
        for _ in range(4 * n):
            req = [m for m in replies if m.get_type() in ("MISSION_REQUEST_INT",
                                                          "MISSION_REQUEST")]
            acks = [m for m in replies if m.get_type() == "MISSION_ACK"]
            if acks:
                if acks[-1].type != 0:
                    raise RuntimeError(f"mission rejected: result {acks[-1].type}")
                break
            if not req:
                raise RuntimeError(f"mission upload: no request in {replies}")
            seq = req[-1].seq
            if seq == 0:
                lat, lon, alt, frame = h.latitude_deg, h.longitude_deg, h.altitude_m, 0
            else:
                (lat, lon), alt, frame = origin.to_geodetic(*pts[seq - 1]), 0.0, 6
            replies = say(mav2.MAVLink_mission_item_int_message(
                1, 1, seq, frame, 16, 0, 1, 0.0, ACCEPT_RADIUS_M, 0.0, float("nan"),
                round(lat * 1e7), round(lon * 1e7), alt, 0))
        else:
            raise RuntimeError("mission upload did not finish")
        log(f"usv-demo: mission of {len(pts)} waypoints accepted")
        _arm(io, say, step)
        if cruise_m_s is not None:
            r = say(mav2.MAVLink_command_long_message(1, 1, 178, 0, 1.0, cruise_m_s, -1.0,
                                                      0, 0, 0, 0))
            if not any(m.get_type() == "COMMAND_ACK" and m.result == 0 for m in r):
                raise RuntimeError(f"DO_CHANGE_SPEED {cruise_m_s:g} m/s refused")
        r = say(mav2.MAVLink_command_long_message(1, 1, 176, 0, 1, ROVER_AUTO, 0, 0, 0, 0, 0))
        if not any(m.get_type() == "COMMAND_ACK" and m.result == 0 for m in r):
            raise RuntimeError("AUTO refused")
        t_auto = io.node.t_s
        log(f"usv-demo: AUTO at sim t = {t_auto:.1f} s ({name}) — flying the mission")
        if loiter_s is not None:
            while io.node.t_s < t_auto + loiter_from_auto_s - 1e-9:
                step()
            return _loiter(run_dir, io, say, step, truth, name, seed, calm, loiter_s, log,
                           nav_filter, vehicle=ap.vehicle, from_auto_s=loiter_from_auto_s,
                           setup=run_setup), True
        while io.node.t_s < t_auto + sim_limit_s:
            step()
            if len(pts) in reached:
                completed = True
                break
    finally:
        runner.close()
        truth.close()
    summary = write_report(run_dir, reached, t_auto, name, cruise_m_s, pts)
    # tracking proper: the true distance from the path guidance planned (fillets, rejoins)
    summary["rms_cross_track_to_plan_m"] = (
        round(math.sqrt(sum(e * e for e in to_plan) / len(to_plan)), 3) if to_plan else None)
    summary["max_cross_track_to_plan_m"] = (
        round(max(abs(e) for e in to_plan), 3) if to_plan else None)
    # the off-track alarm (vehicle.failsafe.track_limit_m): how often it sounded, when
    alarms = [e for e in ap.vehicle.failsafes.events if e.name == "track" and e.active]
    summary["track_alarms"] = len(alarms)
    summary["track_alarm_times_s"] = [round(e.t_s - t_auto, 1) for e in alarms]
    summary["harness"] = "inprocess-lockstep"
    summary["seed"] = seed
    summary["calm"] = calm
    summary["waves"] = io.node.plant.environment.waves_on
    summary["nav"] = nav
    summary["wave_preview"] = wave_preview
    summary.update(run_setup)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (run_dir / "autopilot-stderr.log").write_text("\n".join(lines) + "\n")
    return summary, completed


def _arm(io, say, step, limit_s: float = 120.0) -> None:
    """MAV_CMD_COMPONENT_ARM_DISARM until accepted (the filter converges on the sensors first),
    stepping the lockstep loop between tries; ``RuntimeError`` after ``limit_s`` simulated s."""
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    t_limit = io.node.t_s + limit_s
    while True:
        r = say(mav2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        if any(m.get_type() == "COMMAND_ACK" and m.result == 0 for m in r):
            return
        if io.node.t_s > t_limit:
            raise RuntimeError(f"arming refused for {limit_s:g} s of simulated time")
        for _ in range(4):
            step()


class _LastEstimate:
    """The navigation filter, keeping the estimate it last gave the tick (for the report).

    With ``truth`` (a callable giving the plant's true :class:`VesselState`), a valid estimate's
    pose and velocity are replaced by the truth (``--nav truth``); validity, variances and the
    current estimate stay the filter's. With ``current`` (a callable giving the plant's true
    current, north and east m/s), a valid estimate's current is replaced by it (``--current
    truth``)."""

    def __init__(self, inner, truth=None, current=None) -> None:
        self.inner = inner
        self.truth = truth
        self.current = current
        self.last = None

    def push(self, m) -> None:
        self.inner.push(m)

    def estimate(self, t_s: float):
        e = self.inner.estimate(t_s)
        if self.truth is not None and e.xy_valid:
            s = self.truth()
            e = dataclasses.replace(e, state=dataclasses.replace(
                e.state, x_m=s.x_m, y_m=s.y_m, psi_rad=s.psi_rad, u_m_s=s.u_m_s,
                v_m_s=s.v_m_s, r_rad_s=s.r_rad_s))
        if self.current is not None and e.xy_valid:
            cn, ce = self.current()
            e = dataclasses.replace(e, state=dataclasses.replace(
                e.state, current_n_m_s=float(cn), current_e_m_s=float(ce)))
        self.last = e
        return e

    def __getattr__(self, name):
        return getattr(self.inner, name)


#: The largest GUIDED target offset from home usv-demo accepts (m, each of north and east)
MAX_GUIDED_OFFSET_M = 5000.0


def check_guided_target(ne_m, label: str = "GUIDED target") -> tuple[float, float]:
    """A GUIDED target (north, east of home, m; a pair, or text like "28,28") as two finite
    floats within ±:data:`MAX_GUIDED_OFFSET_M`, or ``ValueError`` saying what is allowed."""
    parts = ne_m.split(",") if isinstance(ne_m, str) else ne_m
    try:
        n, e = (float(v) for v in parts)
    except (TypeError, ValueError):
        raise ValueError(f"{label} {ne_m!r}: give two numbers, metres north and east of "
                         "home, like 28,28") from None
    if not all(math.isfinite(v) and abs(v) <= MAX_GUIDED_OFFSET_M for v in (n, e)):
        raise ValueError(f"{label} {ne_m!r}: north and east must be finite and within "
                         f"±{MAX_GUIDED_OFFSET_M:g} m of home")
    return n, e


def _p95(v: list[float]) -> float | None:
    """The 95th percentile of a sorted list (None, JSON null, when it is empty)."""
    return round(v[min(len(v) - 1, round(0.95 * (len(v) - 1)))], 3) if v else None


def _sample_hold(io, step, nav_filter, hold_s: float, point_ne_m: tuple[float, float],
                 est_point_ne_m: tuple[float, float] | None, on_step=None):
    """Step the lockstep loop for ``hold_s`` simulated seconds from now; returns (the truth's,
    the estimate's) lists of (s since the start, m from the point): the truth's distance from
    ``point_ne_m``, the estimate's from ``est_point_ne_m`` (none when that is None).
    ``on_step(state)`` sees the plant's true state after every step."""
    t0 = io.node.t_s
    (px, py), d, d_est = point_ne_m, [], []
    while io.node.t_s < t0 + hold_s:
        step()
        s_ = io.node.plant.state
        d.append((s_.t_s - t0, math.hypot(s_.x_m - px, s_.y_m - py)))
        if on_step is not None:
            on_step(s_)
        e_ = nav_filter.last.state if nav_filter.last is not None else None
        if est_point_ne_m is not None and e_ is not None:
            d_est.append((s_.t_s - t0, math.hypot(e_.x_m - est_point_ne_m[0],
                                                  e_.y_m - est_point_ne_m[1])))
    return d, d_est


def _guided(run_dir, io, say, step, truth, name, seed, calm, hold_s, target, origin,
            accept_m, limit_s, log, nav_filter, setup=None) -> dict:
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    _arm(io, say, step)
    r = say(mav2.MAVLink_command_long_message(1, 1, 176, 0, 1, 15, 0, 0, 0, 0, 0))  # GUIDED
    if not any(m.get_type() == "COMMAND_ACK" and m.result == 0 for m in r):
        raise RuntimeError("GUIDED refused")
    lat, lon = origin.to_geodetic(*target)
    # position only: velocity, acceleration, yaw and yaw rate ignored
    ignore = 0
    for name in ("VX", "VY", "VZ", "AX", "AY", "AZ", "YAW", "YAW_RATE"):
        ignore |= getattr(mav2, f"POSITION_TARGET_TYPEMASK_{name}_IGNORE")
    say(mav2.MAVLink_set_position_target_global_int_message(
        0, 1, 1, mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, ignore, round(lat * 1e7),
        round(lon * 1e7), 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
    t0 = io.node.t_s
    log(f"usv-demo: GUIDED at sim t = {t0:.1f} s ({name}) to {target[0]:g} m N, "
        f"{target[1]:g} m E of home")
    tn, te = target
    while True:
        step()
        e_ = nav_filter.last.state if nav_filter.last is not None else None
        if e_ is not None and math.hypot(e_.x_m - tn, e_.y_m - te) < accept_m:
            break
        if io.node.t_s - t0 > limit_s:
            raise RuntimeError(f"GUIDED: the estimate never came within {accept_m:g} m of the "
                               f"target in {limit_s:g} s of simulated time")
    t_arr = io.node.t_s
    s0 = io.node.plant.state
    log(f"usv-demo: arrived at sim t = {t_arr:.1f} s, holding for {hold_s:g} s")
    d, d_est = _sample_hold(io, step, nav_filter, hold_s, (tn, te), (tn, te))
    truth.close()
    dist = sorted(x for _, x in d)
    first = [x for t, x in d if t < 40.0]
    summary = {"mode": "GUIDED", "controller": name, "target_ne_m": [tn, te],
               "duration_s": hold_s, "arrival_s": round(t_arr - t0, 2),
               "speed_at_arrival_m_s": round(math.hypot(s0.u_m_s, s0.v_m_s), 3),
               "heading_at_arrival_deg": round(math.degrees(s0.psi_rad) % 360.0, 1),
               "heading_at_end_deg": round(math.degrees(io.node.plant.state.psi_rad) % 360.0, 1),
               "p95_distance_m": _p95(dist), "max_distance_m": round(dist[-1], 3),
               "mean_distance_m": round(sum(dist) / len(dist), 3),
               "max_distance_first_40s_m": round(max(first), 3) if first else None,
               "p95_distance_after_60s_m": _p95(sorted(x for t, x in d if t >= 60.0)),
               "p95_estimate_distance_m": _p95(sorted(x for _, x in d_est)),
               "p95_estimate_distance_after_60s_m": _p95(sorted(x for t, x in d_est
                                                                 if t >= 60.0)),
               "sim_time_s": io.node.t_s,
               "harness": "inprocess-lockstep", "seed": seed, "calm": calm,
               "waves": io.node.plant.environment.waves_on, **(setup or {})}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _loiter(run_dir, io, say, step, truth, name, seed, calm, loiter_s, log, nav_filter,
            drift_before_s: float = 0.0, vehicle=None, from_auto_s: float = 0.0,
            setup=None) -> dict:
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    if from_auto_s == 0.0:
        _arm(io, say, step)
    r = say(mav2.MAVLink_command_long_message(1, 1, 176, 0, 1, 5, 0, 0, 0, 0, 0))  # LOITER
    if not any(m.get_type() == "COMMAND_ACK" and m.result == 0 for m in r):
        raise RuntimeError("LOITER refused")
    p0 = io.node.plant.state
    t0 = io.node.t_s
    e0 = nav_filter.last.state if nav_filter.last is not None else None
    # the point the vehicle holds, in truth: under way its stopping point ahead of the estimate
    ahead = (0.0, 0.0)
    if vehicle is not None and vehicle.hold_point is not None and e0 is not None:
        ahead = (vehicle.hold_point[0] - e0.x_m, vehicle.hold_point[1] - e0.y_m)
    px, py = p0.x_m + ahead[0], p0.y_m + ahead[1]
    speed0 = math.hypot(p0.u_m_s, p0.v_m_s)
    c0, s0 = math.cos(p0.psi_rad), math.sin(p0.psi_rad)
    chi = math.atan2(s0 * p0.u_m_s + c0 * p0.v_m_s, c0 * p0.u_m_s - s0 * p0.v_m_s)
    past = [0.0]  # how far the boat ran past the point along its course at the switch

    def run_past(s_) -> None:
        past[0] = max(past[0], (s_.x_m - px) * math.cos(chi) + (s_.y_m - py) * math.sin(chi))

    log(f"usv-demo: LOITER at sim t = {t0:.1f} s ({name}), holding for {loiter_s:g} s")
    # and the estimate's distance from the point it was at (what control sees)
    d, d_est = _sample_hold(io, step, nav_filter, loiter_s, (px, py),
                            None if e0 is None else (e0.x_m + ahead[0], e0.y_m + ahead[1]),
                            run_past)
    truth.close()
    dist = sorted(x for _, x in d)
    late = sorted(x for t, x in d if t >= 60.0)

    summary = {"mode": "LOITER", "controller": name, "duration_s": loiter_s,
               "drift_before_s": drift_before_s, "auto_before_s": from_auto_s,
               "speed_at_switch_m_s": round(speed0, 3),
               "hold_point_ahead_m": round(math.hypot(*ahead), 3),
               "max_past_point_m": round(past[0], 3),
               "p95_distance_m": _p95(dist), "max_distance_m": round(dist[-1], 3),
               "p95_distance_after_60s_m": _p95(late),
               "p95_estimate_distance_m": _p95(sorted(x for _, x in d_est)),
               "p95_estimate_distance_after_60s_m": _p95(sorted(x for t, x in d_est if t >= 60.0)),
               "sim_time_s": io.node.t_s,
               "harness": "inprocess-lockstep", "seed": seed, "calm": calm,
               "waves": io.node.plant.environment.waves_on, **(setup or {})}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


# =============================================================================== report
def _truth(path: Path) -> list[dict[str, float]]:
    with path.open() as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _active_leg(t_s: float, leg_start_s: list[float], n_legs: int) -> int | None:
    """The leg active at ``t_s`` (the last one started by then), or None before the first or
    after the last leg."""
    i = max((k for k, t in enumerate(leg_start_s) if t_s >= t), default=None)
    return i if i is not None and i < n_legs else None


def cross_track(rows: list[dict[str, float]], legs: list[tuple[tuple[float, float],
                tuple[float, float]]], leg_start_s: list[float]) -> list[tuple[float, float]]:
    """(t, signed cross-track m) of every truth row on the leg active at its time.

    Leg i runs from waypoint i−1 (home for i = 0) to waypoint i and is active from
    ``leg_start_s[i]`` (the arrival at the previous waypoint) on. Positive: right of the leg.
    """
    out = []
    for r in rows:
        i = _active_leg(r["t_s"], leg_start_s, len(legs))
        if i is None:
            continue
        (n0, e0), (n1, e1) = legs[i]
        a = math.atan2(e1 - e0, n1 - n0)
        out.append((r["t_s"], -(r["x_m"] - n0) * math.sin(a) + (r["y_m"] - e0) * math.cos(a)))
    return out


def path_error(rows: list[dict[str, float]], legs: list[tuple[tuple[float, float],
               tuple[float, float]]], leg_start_s: list[float]) -> list[tuple[float, float]]:
    """(t, m) of every truth row: its distance from the mission path where the boat is, the
    nearest point of the active leg *segment* or of the legs before and after it.

    :func:`cross_track` measures from the active leg's line, and that leg becomes active when
    the previous waypoint is reached: within its acceptance radius R, still before the corner.
    At that instant the boat, on the path, is R sin(turn) from the new leg's line (6.9 m for
    the demonstration's 8 m radius and 60° turns), a floor under its max that is the switch,
    not the boat. Here the boat on the path is 0 m from it wherever it is; an overshoot past a
    corner is its distance from the corner or the next leg, and a boat far off is measured
    only against the legs around the one it flies (not against a leg elsewhere it happens to
    cross)."""
    out = []
    for r in rows:
        i = _active_leg(r["t_s"], leg_start_s, len(legs))
        if i is None:
            continue
        n, e = r["x_m"], r["y_m"]
        out.append((r["t_s"], min(segment_distance_m(n, e, *legs[k])
                                  for k in range(max(0, i - 1), min(len(legs), i + 2)))))
    return out


def turn_overshoots(rows: list[dict[str, float]], legs: list[tuple[tuple[float, float],
                    tuple[float, float]]], leg_start_s: list[float]) -> list[float]:
    """Per turn (waypoint i between leg i−1 and leg i), the largest excursion (m) of the true
    path to the outside of the turn, measured from leg i while the boat is on its first half."""
    out = []
    for i in range(1, min(len(legs), len(leg_start_s))):
        (a0, a1), (b0, b1) = legs[i - 1], legs[i]
        c_in = math.atan2(a1[1] - a0[1], a1[0] - a0[0])
        c_out = math.atan2(b1[1] - b0[1], b1[0] - b0[0])
        turn = math.remainder(c_out - c_in, 2.0 * math.pi)
        length = math.dist(b0, b1)
        t0 = leg_start_s[i]
        t1 = leg_start_s[i + 1] if i + 1 < len(leg_start_s) else math.inf
        worst = 0.0
        for r in rows:
            if not t0 <= r["t_s"] < t1:
                continue
            dn, de = r["x_m"] - b0[0], r["y_m"] - b0[1]
            along = dn * math.cos(c_out) + de * math.sin(c_out)
            if along > 0.5 * length:
                continue
            xt = -dn * math.sin(c_out) + de * math.cos(c_out)  # + right of the leg
            worst = max(worst, -math.copysign(1.0, turn) * xt)
        out.append(worst)
    return out


def write_report(run_dir: Path, reached: dict[int, float], t_auto_s: float,
                 controller: str, cruise_m_s: float | None = None,
                 mission_ne_m=MISSION_NE_M) -> dict:
    rows = _truth(run_dir / "truth.csv")
    pts = [(0.0, 0.0), *mission_ne_m]
    legs = list(itertools.pairwise(pts))
    starts = [t_auto_s] + [reached[k] for k in sorted(reached) if k < len(legs)]
    last = max(reached.values(), default=t_auto_s)
    rows_flown = [r for r in rows if t_auto_s <= r["t_s"] <= last]
    xt = cross_track(rows_flown, legs, starts)
    pe = path_error(rows_flown, legs, starts)
    overs = turn_overshoots(rows_flown, legs, starts)
    rms = math.sqrt(sum(e * e for _, e in xt) / len(xt)) if xt else float("nan")
    rms_path = math.sqrt(sum(e * e for _, e in pe) / len(pe)) if pe else float("nan")
    summary = {
        "waypoints_total": len(mission_ne_m),
        "waypoints_reached": sum(1 for k in reached if 1 <= k <= len(mission_ne_m)),
        "rms_cross_track_m": round(rms, 3),
        "max_cross_track_m": round(max((abs(e) for _, e in xt), default=float("nan")), 3),
        "rms_path_error_m": round(rms_path, 3),
        "max_path_error_m": round(max((e for _, e in pe), default=float("nan")), 3),
        "worst_turn_overshoot_m": round(max(overs, default=0.0), 3),
        "turn_overshoots_m": [round(o, 3) for o in overs],
        "arrival_times_s": {str(k): round(reached[k] - t_auto_s, 2) for k in sorted(reached)},
        "sim_time_s": round(rows[-1]["t_s"], 2) if rows else 0.0,
        "controller": controller,
        "cruise_m_s": cruise_m_s,
    }
    with (run_dir / "arrivals.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["seq", "north_m", "east_m", "reached_sim_time_s", "after_auto_s"])
        for k, (n, e) in enumerate(mission_ne_m, start=1):
            got = k in reached
            w.writerow([k, n, e, f"{reached[k]:.2f}" if got else "",
                        f"{reached[k] - t_auto_s:.2f}" if got else ""])
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _plot(run_dir / "path.png", rows, pts, xt,
          f"{controller}" + (f", cruise {cruise_m_s:g} m/s" if cruise_m_s else ""))
    return summary


def _plot(path: Path, rows, pts, xt, title: str = "") -> None:
    from sitl.extras import pyplot

    plt = pyplot()

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5))
    a1.plot([p[1] for p in pts], [p[0] for p in pts], "o--", color="0.5", label="mission")
    for k, (n, e) in enumerate(pts[1:], start=1):
        a1.annotate(str(k), (e, n), textcoords="offset points", xytext=(5, 5))
    a1.plot([r["y_m"] for r in rows], [r["x_m"] for r in rows], "-", label="true path")
    a1.set_xlabel("east [m]")
    a1.set_ylabel("north [m]")
    a1.set_aspect("equal")
    a1.legend()
    a1.set_title("path vs mission" + (f" ({title})" if title else ""))
    a2.plot([t for t, _ in xt], [e for _, e in xt])
    a2.set_xlabel("simulation time [s]")
    a2.set_ylabel("cross-track error [m] (+ right of the leg)")
    a2.grid(True)
    a2.set_title("cross-track error")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# =============================================================================== command line
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="usv-demo", description=__doc__.splitlines()[0])
    p.add_argument("--speedup", type=float, default=2.0,
                   help=f"simulation seconds per wall second, 0 < K <= {MAX_SPEEDUP:g} "
                        "(default 2)")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help="report folder (default a fresh runs/demo-YYYYmmdd-HHMMSS)")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="also write the summary here")
    p.add_argument("--seed", type=int, default=1, help="plant seed (default 1)")
    p.add_argument("--calm", action="store_true", help="no current, wind or waves")
    p.add_argument("--no-waves", action="store_true",
                   help="current and wind only (issue 10's station-keeping setting)")
    p.add_argument("--timeout-s", type=float, default=600.0,
                   help="wall-clock limit for the mission (default 600 s)")
    p.add_argument("--serve", action="store_true",
                   help="no demonstration client: serve udp 127.0.0.1:14550 until SIGINT")
    p.add_argument("--bus", default=None, metavar="SPEC",
                   help="the CAN bus instead of a local gateway this run starts: "
                        "socketcan:CHANNEL (e.g. socketcan:vcan0, scripts/setup_vcan.sh) or "
                        "remote:[HOST:]PORT (a gateway already running)")
    p.add_argument("--serve-port", type=int, default=14550, metavar="PORT",
                   help="--serve: the UDP port on 127.0.0.1 the autopilot sends to, where your "
                        "ground station listens (1024-65535, default 14550, QGC's)")
    p.add_argument("--controller", choices=CONTROLLERS, default=None,
                   help="the autopilot's mission controller (default the config's "
                        "vehicle.navigation.controller: rdo-mpc)")
    p.add_argument("--cruise", type=float, default=None, metavar="U",
                   help="cruise speed in m/s, set by the station with MAV_CMD_DO_CHANGE_SPEED "
                        "(default the config's)")
    p.add_argument("--inprocess", action="store_true",
                   help="one process, in lockstep on the plant's clock: the same autopilot "
                        "against the plant on a virtual CAN bus (deterministic; no --speedup)")
    p.add_argument("--sim-limit-s", type=float, default=1500.0,
                   help="--inprocess: simulated-time limit of the mission (default 1500 s)")
    p.add_argument("--loiter-s", type=float, default=None, metavar="S",
                   help="--inprocess: no mission; LOITER where the boat is for S simulated "
                        "seconds and report the distance from the point (p95, max)")
    p.add_argument("--loiter-after-s", type=float, default=0.0, metavar="S",
                   help="--loiter-s: let the boat drift S simulated seconds, disarmed, before "
                        "it arms and LOITERs (default 0: at once)")
    p.add_argument("--loiter-from-auto-s", type=float, default=0.0, metavar="S",
                   help="--loiter-s: fly the demonstration mission in AUTO for S simulated "
                        "seconds (at --cruise), then switch to LOITER under way")
    p.add_argument("--guided-to", default=None, metavar="N,E",
                   help="--loiter-s: no mission; GUIDED to the point N m north, E m east of "
                        "home (SET_POSITION_TARGET_GLOBAL_INT), then the distance from it over "
                        "the --loiter-s S after arrival (the gateway test's hold is 28,28)")
    p.add_argument("--flight-log", type=Path, default=None, metavar="FILE",
                   help="--inprocess: the autopilot's onboard flight log, one row per control "
                        "tick (a new file; `usv-sim plot-log FILE` plots it)")
    p.add_argument("--nav", choices=NAV_SOURCES, default="filter",
                   help="--inprocess: what the controller navigates on: the navigation "
                        "filter's estimate (default, the product) or, as a diagnostic, the "
                        "plant's true state")
    p.add_argument("--current", choices=CURRENT_SOURCES, default="filter",
                   help="--inprocess: the water current in the controller's estimate: the "
                        "filter's (default; it does not estimate one) or, as a diagnostic for "
                        "the current-aware MPC, the plant's true current")
    add_mission_config_arguments(p)  # the autopilot's own, passed on to it
    p.add_argument("--wave-preview", action="store_true",
                   help="--inprocess, the mission, rdo-mpc: a diagnostic: while tracking, the "
                        "MPC is told the plant's true wave loads over its horizon (what a "
                        "perfect wave predictor would give it)")
    return p


def _check(a: argparse.Namespace) -> str | None:
    if not (math.isfinite(a.speedup) and 0.0 < a.speedup <= MAX_SPEEDUP):
        return f"--speedup must be in (0, {MAX_SPEEDUP:g}], got {a.speedup}"
    if not (math.isfinite(a.timeout_s) and a.timeout_s > 0):
        return f"--timeout-s must be a positive number of seconds, got {a.timeout_s}"
    if a.seed < 0:
        return f"--seed must be >= 0, got {a.seed}"
    if a.cruise is not None and not (math.isfinite(a.cruise) and 0.0 < a.cruise <= 6.0):
        return f"--cruise must be a speed in (0, 6] m/s, got {a.cruise}"
    if a.bus is not None:
        if a.inprocess:
            return "--bus and --inprocess exclude each other (--inprocess uses a virtual bus)"
        try:
            parse_bus_spec(a.bus)
        except BusConfigError as exc:
            return str(exc)
    if not 1024 <= a.serve_port <= 65535:
        return f"--serve-port must be a UDP port in 1024...65535, got {a.serve_port}"
    if a.serve_port != 14550 and not a.serve:
        return "--serve-port needs --serve (the demonstration client finds the autopilot itself)"
    if a.inprocess and a.serve:
        return "--inprocess and --serve exclude each other (--serve needs the processes)"
    if a.loiter_s is not None and not (a.inprocess and math.isfinite(a.loiter_s)
                                       and a.loiter_s > 0):
        return f"--loiter-s needs --inprocess and a positive number of seconds, got {a.loiter_s}"
    if a.loiter_after_s != 0.0 and a.loiter_s is None:
        return "--loiter-after-s needs --loiter-s"
    if not (math.isfinite(a.loiter_after_s) and 0.0 <= a.loiter_after_s <= 3600.0):
        return f"--loiter-after-s must be in [0, 3600] s, got {a.loiter_after_s}"
    if not (math.isfinite(a.loiter_from_auto_s) and 0.0 <= a.loiter_from_auto_s <= 3600.0):
        return f"--loiter-from-auto-s must be in [0, 3600] s, got {a.loiter_from_auto_s}"
    if a.loiter_from_auto_s != 0.0 and (a.loiter_s is None or a.loiter_after_s != 0.0):
        return "--loiter-from-auto-s needs --loiter-s and excludes --loiter-after-s"
    if a.guided_to is not None:
        try:
            check_guided_target(a.guided_to, "--guided-to")
        except ValueError as exc:
            return str(exc)
        if a.loiter_s is None or a.loiter_after_s != 0.0 or a.loiter_from_auto_s != 0.0:
            return ("--guided-to needs --loiter-s (the hold after arrival) and excludes "
                    "--loiter-after-s and --loiter-from-auto-s")
    if a.flight_log is not None:
        if not a.inprocess:
            return ("--flight-log needs --inprocess (as processes, give usv-autopilot its own "
                    "--flight-log)")
        if a.flight_log.exists():
            return f"--flight-log {a.flight_log}: the file exists; give a new one"
    if a.calm and a.no_waves:
        return "--calm and --no-waves exclude each other (--calm has no waves either)"
    if a.nav != "filter" and not a.inprocess:
        return "--nav truth needs --inprocess (the processes navigate on the filter only)"
    if a.current != "filter" and not a.inprocess:
        return "--current truth needs --inprocess (it reads the plant, which a process cannot)"
    try:  # checked before anything starts
        ccfg, _ = load_mission_configs(a.controller_config, a.guidance_config)
    except ConfigError as exc:
        return str(exc)
    if a.current != "filter":
        try:
            check_current_truth_controller(a.controller, load_config(), ccfg)
        except ValueError as exc:
            return str(exc)
    if a.wave_preview:
        if not a.inprocess:
            return "--wave-preview needs --inprocess (it reads the plant, which a process cannot)"
        if a.loiter_s is not None or a.guided_to is not None:
            return "--wave-preview is for the mission: it excludes --loiter-s and --guided-to"
    if not (math.isfinite(a.sim_limit_s) and a.sim_limit_s > 0):
        return f"--sim-limit-s must be a positive number of seconds, got {a.sim_limit_s}"
    if a.report is not None and a.report.exists() and any(a.report.iterdir()):
        return f"--report {a.report}: the folder exists and is not empty; give a fresh one"
    return None


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    why = _check(a)
    if why is not None:
        print(f"usv-demo: {why}", file=sys.stderr)
        return 2
    if a.wave_preview:
        try:  # before anything runs or is written
            check_wave_preview_controller(a.controller, load_config())
        except ValueError as exc:
            print(f"usv-demo: {exc}", file=sys.stderr)
            return 2
    run_dir = a.report or Path("runs") / datetime.now().strftime("demo-%Y%m%d-%H%M%S")
    if a.inprocess:
        summary, completed = run_inprocess(run_dir, controller=a.controller, cruise_m_s=a.cruise,
                                           seed=a.seed, calm=a.calm, no_waves=a.no_waves,
                                           sim_limit_s=a.sim_limit_s,
                                           loiter_s=a.loiter_s, loiter_after_s=a.loiter_after_s,
                                           loiter_from_auto_s=a.loiter_from_auto_s,
                                           guided_to_ne_m=(None if a.guided_to is None else
                                                           check_guided_target(a.guided_to)),
                                           nav=a.nav, flight_log=a.flight_log,
                                           wave_preview=a.wave_preview, current=a.current,
                                           controller_config=a.controller_config,
                                           guidance_config=a.guidance_config)
        print("usv-demo: " + json.dumps(summary))
        if a.json is not None:
            a.json.parent.mkdir(parents=True, exist_ok=True)
            a.json.write_text(json.dumps(summary, indent=2) + "\n")
        print(f"usv-demo: report in {run_dir}")
        return 0 if completed else 1
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    mavlink = ("udpin:127.0.0.1:0", f"udpout:127.0.0.1:{a.serve_port}") if a.serve else (
        "udpin:127.0.0.1:0",)
    ap_args = ("--tlog", str(run_dir / "flight.tlog"))
    if a.controller is not None:
        ap_args += ("--controller", a.controller)
    if a.controller_config is not None:
        ap_args += ("--controller-config", str(a.controller_config.resolve()))
    if a.guidance_config is not None:
        ap_args += ("--guidance-config", str(a.guidance_config.resolve()))
    system = SitlSystem(run_dir, speedup=a.speedup, seed=a.seed, calm=a.calm,
                        no_waves=a.no_waves,
                        mavlink=mavlink, autopilot_args=ap_args, bus=a.bus)
    print(f"usv-demo: starting gateway, usv-sitl and usv-autopilot at {a.speedup:g}x "
          f"(logs in {run_dir})")
    station = None
    completed = False
    reached: dict[int, float] = {}
    t_auto = 0.0
    try:
        system.start()
        if a.serve:
            print(f"usv-demo: serving; connect QGroundControl/MAVProxy to udp 127.0.0.1:"
                  f"{a.serve_port} (mavproxy.py --master=udpin:127.0.0.1:{a.serve_port}); "
                  "Ctrl-C stops", flush=True)
            while not stop.wait(0.5):
                if system.autopilot.poll() is not None or system.sitl.poll() is not None:
                    print("usv-demo: a process ended", file=sys.stderr)
                    break
        else:
            station = Station(system.mavlink_port)
            reached, t_auto, completed = fly(station, system, a.timeout_s, a.cruise)
    except RuntimeError as exc:
        print(f"usv-demo: {exc}", file=sys.stderr)
    finally:
        if station is not None:
            station.close()
        codes = system.stop()
    print(f"usv-demo: stopped (exit status autopilot {codes.autopilot}, usv-sitl {codes.sitl}, "
          f"gateway {codes.gateway})")
    clean = codes.autopilot == 0 and codes.sitl == 0
    if a.serve:
        return 0 if clean else 1
    if (run_dir / "truth.csv").exists():
        m = re.search(r"controller (\S+)", system.autopilot_log.read_text())
        summary = write_report(run_dir, reached, t_auto, m.group(1) if m else "unknown",
                               a.cruise)
        print("usv-demo: " + json.dumps(summary))
        if a.json is not None:
            a.json.parent.mkdir(parents=True, exist_ok=True)
            a.json.write_text(json.dumps(summary, indent=2) + "\n")
        print(f"usv-demo: report in {run_dir}")
    return 0 if completed and clean else 1


if __name__ == "__main__":
    sys.exit(main())
