"""The SITL plant and the autopilot as separate processes on the local CAN gateway.

Three processes: the python-can-remote gateway on 127.0.0.1, ``usv-sitl run`` (the plant,
drives and sensors) and ``usv-autopilot --can config/can_sitl.yaml`` (the boat's code: CAN
sensor driver → navigation filter → tick → thruster driver), all on the plant's simulation
time at ``--speedup``. The test is a ground station (pymavlink) and a bus client. It polls for
positive conditions with deadlines (wall-clock bounds only; no timing figure is asserted).

Named so that ``pytest -k "can or bus or e2e or watchdog"`` selects them.
"""

from __future__ import annotations

import csv
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest
from pymavlink import mavutil

from autopilot.config import load_config
from autopilot.vehicle.geo import GeoOrigin
from drivers.can_bus import CanEndpoint, open_bus, socketcan_available
from drivers.can_config import load_can_config, resolve_dbc
from drivers.can_dbc import load_database
from drivers.can_gateway import GatewayProcess
from drivers.nav_can import SystemTimeClock
from drivers.thruster_can import ThrusterDriver, decode_status
from sitl.launch import SitlSystem, stop_process, wait_for_line

ROOT = Path(__file__).resolve().parent.parent
CAN_SITL = ROOT / "config" / "can_sitl.yaml"
SPEEDUP = 2.0  # the shared 2-core CI machine keeps up with 2x; the docs measure more
GUIDED = 15
HOLD_S = 40.0  # simulated seconds the station is watched after arrival
# The controller the SocketCAN case flies: the autopilot's default (guidance + the RDO-MPC)
# unless this names another. scripts/vcan_qemu.sh sets it to los-pid in CI's emulated guest,
# where the RDO-MPC's run takes 795 s of the guest's 900 (docs/can.md, "SocketCAN and vcan").
VCAN_CONTROLLER_ENV = "USV_VCAN_TEST_CONTROLLER"
VCAN_CONTROLLERS = ("rdo-mpc", "los-pid")


@pytest.fixture()
def gateway():
    with GatewayProcess() as gw:
        yield gw


def _sitl(gw: GatewayProcess, tmp: Path, *extra: str) -> tuple[subprocess.Popen, Path]:
    log = tmp / "sitl.err"
    with log.open("w") as f:
        p = subprocess.Popen([sys.executable, "-m", "sitl.sitl_cli", "run", "--gateway-port",
                              str(gw.port), *extra], stdout=subprocess.DEVNULL, stderr=f,
                             cwd=ROOT)
    wait_for_line(p, log, r"usv-sitl: running", 120.0)
    return p, log


# ============================================================================ environment
def test_can_plant_process_no_waves_runs_current_and_wind_only(gateway, tmp_path):
    """``usv-sitl run --no-waves``: the plant process's ready line, written from its own
    environment, says it runs without waves (and nothing of the kind without the flag)."""
    for extra, says in ((("--no-waves",), True), ((), False)):
        p, log = _sitl(gateway, tmp_path, "--speedup", "2", *extra)
        try:
            ready = next(x for x in log.read_text().splitlines() if "usv-sitl: running" in x)
            assert ("no waves" in ready) is says, ready
        finally:
            stop_process(p)


# =============================================================================== watchdog
def _plant_view(log: Path, db, epoch: str):
    """From the plant's own candump: (sim time of every valid command received, every port
    status the plant sent as (sim time, status)), in the order the plant logged them."""
    clock = SystemTimeClock(epoch)
    cmd_id = db.message("ThrusterCommand").frame_id
    st_id = db.message("ThrusterStatusPort").frame_id
    rx, status = [], []
    with can.LogReader(log) as r:
        for msg in r:
            if not msg.is_rx and clock.handle(msg, db):
                continue
            if msg.is_rx and msg.arbitration_id == cmd_id:
                rx.append(clock.now_s)  # handled in the step that starts at this time
            elif not msg.is_rx and msg.arbitration_id == st_id:
                status.append((clock.now_s, decode_status(db, "port", bytes(msg.data),
                                                          clock.now_s)))
    return rx, status


@pytest.mark.slow
def test_can_plant_process_watchdog_zeroes_thrust_after_commands_stop(gateway, tmp_path):
    """A bus client commands 3 kN through the ThrusterDriver for 3 s, then goes silent. In the
    plant's own candump log, on its simulation time: the first status after the last command
    it received says tripped and disabled (thrust setpoint 0) within the watchdog period
    (0.25 s) + one status period (0.05 s) + one plant step (0.05 s); the delivered thrust
    then decays below 5 % within 1.5 s (actuator lag 0.3 s)."""
    plant_log = tmp_path / "sitl.log"
    sitl, log = _sitl(gateway, tmp_path, "--speedup", "2", "--calm", "--candump",
                      str(plant_log))
    can_cfg = load_can_config(CAN_SITL)
    db = load_database(resolve_dbc(CAN_SITL, can_cfg.dbc))
    ep = CanEndpoint(open_bus(gateway.bus_config))
    clock = SystemTimeClock(can_cfg.nav_driver.sim_epoch_utc)
    status_id = db.message("ThrusterStatusPort").frame_id
    try:
        drv = None
        t_start = t_stop = None
        decayed = False
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not decayed:
            for msg in ep.poll(0.01):
                clock.handle(msg, db)
                if (t_stop is not None and msg.arbitration_id == status_id
                        and clock.now_s > t_stop + 2.0):
                    s = decode_status(db, "port", bytes(msg.data), clock.now_s)
                    decayed = s.watchdog_tripped
            t = clock.now_s
            if t is None:
                continue
            if drv is None:
                drv = ThrusterDriver(can_cfg.thruster_driver, db, ep.send, start_s=t)
                t_start = t
            if t_stop is None:
                drv.tick(t, 3000.0, 3000.0, 0.0, 0.0, True)
                if t - t_start > 3.0:
                    t_stop = t
        assert decayed, "no tripped status 2 s after the commands stopped"
    finally:
        ep.close()
        rc = stop_process(sitl)
    err = log.read_text()
    assert rc == 0 and "stopped cleanly" in err, err
    m = re.search(r"commands (\d+) accepted / (\d+) rejected, (\d+) watchdog trip", err)
    assert m and int(m.group(1)) > 30 and int(m.group(2)) == 0 and int(m.group(3)) >= 1, err

    rx, status = _plant_view(plant_log, db, can_cfg.nav_driver.sim_epoch_utc)
    assert len(rx) > 30
    last = rx[-1]
    running = [s for t, s in status if t <= last]
    assert running[-1].enabled and not running[-1].watchdog_tripped
    assert running[-1].thrust_N > 1000.0  # it did deliver thrust while commanded
    after = [(t, s) for t, s in status if t > last]
    t_trip, first_trip = next((t, s) for t, s in after if s.watchdog_tripped)
    assert t_trip - last <= 0.25 + 0.05 + 0.05 + 1e-6, (t_trip, last)
    assert t_trip - last >= 0.25 - 1e-6  # and not before its period
    assert not first_trip.enabled
    later = [s for t, s in after if t >= t_trip + 1.5]
    assert later and abs(later[0].thrust_N) < 0.05 * 3000.0, later[:1]


# =============================================================================== two processes
def vcan_test_controller(environ=None) -> str | None:
    """The controller $USV_VCAN_TEST_CONTROLLER names for the SocketCAN case (None: unset or
    empty, the autopilot's default); anything else is an error that says what is allowed."""
    value = (os.environ if environ is None else environ).get(VCAN_CONTROLLER_ENV, "").strip()
    if not value:
        return None
    if value not in VCAN_CONTROLLERS:
        raise ValueError(f"{VCAN_CONTROLLER_ENV}={value!r}: expected one of "
                         f"{', '.join(VCAN_CONTROLLERS)} (or unset for the default)")
    return value


def test_the_vcan_cases_controller_comes_from_the_environment():
    assert vcan_test_controller({}) is None
    assert vcan_test_controller({VCAN_CONTROLLER_ENV: " "}) is None
    assert vcan_test_controller({VCAN_CONTROLLER_ENV: "los-pid"}) == "los-pid"
    assert vcan_test_controller({VCAN_CONTROLLER_ENV: "rdo-mpc"}) == "rdo-mpc"
    with pytest.raises(ValueError, match="expected one of rdo-mpc, los-pid"):
        vcan_test_controller({VCAN_CONTROLLER_ENV: "pid"})


def test_vcan_qemu_refuses_an_unknown_controller_before_it_does_anything(tmp_path):
    """scripts/vcan_qemu.sh names a bad VCAN_QEMU_CONTROLLER and exits 64 (not 2 or 3, which
    .ci/run reads as "no guest here"), before it installs, downloads or boots anything."""
    env = {**os.environ, "VCAN_QEMU_CONTROLLER": "pid", "VCAN_QEMU_CACHE": str(tmp_path / "c")}
    r = subprocess.run(["bash", str(ROOT / "scripts" / "vcan_qemu.sh")], env=env,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 64, r.stderr
    assert "VCAN_QEMU_CONTROLLER=pid: expected rdo-mpc or los-pid" in r.stderr
    assert not (tmp_path / "c").exists()


def _truth(path: Path) -> list[dict[str, float]]:
    with path.open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


@pytest.mark.slow
@pytest.mark.parametrize(("bus", "speedup", "target_ned", "hold_s", "slack", "controller"), [
    pytest.param(None, SPEEDUP, (28.0, 28.0), HOLD_S, 1.0, None, id="gateway"),
    # Sized for CI's qemu guest (scripts/vcan_qemu.sh: software emulation, measured 20-40x
    # slower than this machine): the plant runs at a quarter of real time, the point is nearer
    # and the hold shorter, and the wall-clock deadlines are eight times longer. The
    # controller is $USV_VCAN_TEST_CONTROLLER's, else the default (the test reads it).
    # What runs on vcan0 is the bus; the controllers are the same code on either bus.
    pytest.param("socketcan:vcan0", 0.25, (10.0, 10.0), 15.0, 8.0, "from-env",
                 id="socketcan-vcan0"),
])
def test_can_two_processes_hold_a_position_commanded_over_mavlink(tmp_path, bus, speedup,
                                                                  target_ned, hold_s, slack,
                                                                  controller):
    """usv-sitl and usv-autopilot as separate processes on the gateway, or on SocketCAN vcan0
    where the kernel has it (default sea, seed 3, a 10 Hz control tick; sitl.launch.SitlSystem
    starts them). A ground station arms, switches to GUIDED and sends a position 40 m away
    (14 m on vcan) with SET_POSITION_TARGET_GLOBAL_INT. The autopilot, on its navigation
    filter's estimate and with the default mission controller (guidance + the RDO-MPC, whose
    station keeping holds the point; in the qemu guest the LOS + PID fallback, which coasts
    within the loiter radius and drives back beyond it), gets within the acceptance radius
    (5 m) and then keeps station for 40 s (15 s) of simulated time: both its estimate and the
    plant's true position stay within twice the loiter radius (10 m) of the point, and on
    average within it. The bounds are the fallback's, loose for the RDO-MPC: what this test
    shows is the two processes closing the loop over the bus, not how well the boat holds."""
    if bus is not None:
        ok, why = socketcan_available(bus.partition(":")[2])
        if not ok:
            pytest.skip(f"SocketCAN/{bus.partition(':')[2]} not available here: {why}")
    if controller == "from-env":
        controller = vcan_test_controller()
    cfg = load_config()
    h = cfg.vehicle.home
    origin = GeoOrigin(h.latitude_deg, h.longitude_deg)
    lat, lon = origin.to_geodetic(*target_ned)
    system = SitlSystem(tmp_path, speedup=speedup, seed=3, rate_hz=10.0, bus=bus,
                        start_timeout_s=120.0 * slack,
                        autopilot_args=("--controller", controller) if controller else ())
    gcs = None
    t0 = time.monotonic()
    phases = {}
    try:
        system.start()
        phases["started"] = time.monotonic() - t0
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{system.mavlink_port}",
                                         source_system=255, source_component=190,
                                         dialect="ardupilotmega")

        def beat() -> None:
            gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                   mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

        def command(cmd: int, *p: float) -> int | None:
            pp = list(p) + [0.0] * (7 - len(p))
            gcs.mav.command_long_send(1, 1, cmd, 0, *pp)
            end = time.monotonic() + 3.0 * slack
            while time.monotonic() < end:
                beat()
                a = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
                if a is not None and a.command == cmd:
                    return int(a.result)
            return None

        # arming needs a valid position: the filter has to converge on the CAN sensors first
        deadline = time.monotonic() + 60.0 * slack
        while command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) != 0:
            assert time.monotonic() < deadline, system.autopilot_log.read_text()[-3000:]
            time.sleep(0.2)
        phases["armed"] = time.monotonic() - t0
        assert command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                       mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED) == 0, \
            system.autopilot_log.read_text()[-3000:]
        gcs.mav.set_position_target_global_int_send(
            0, 1, 1, mavutil.mavlink.MAV_FRAME_GLOBAL_INT, 0b110111111000,
            round(lat * 1e7), round(lon * 1e7), 0.0, 0, 0, 0, 0, 0, 0, 0, 0)

        # arrival, on the autopilot's estimate (GLOBAL_POSITION_INT)
        arrived_ms = None
        est = []
        deadline = time.monotonic() + 120.0 * slack
        while time.monotonic() < deadline:
            beat()
            m = gcs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.2)
            if m is None:
                continue
            n, e = origin.to_ned(m.lat * 1e-7, m.lon * 1e-7)
            d = math.hypot(n - target_ned[0], e - target_ned[1])
            est.append((m.time_boot_ms * 1e-3, d))
            if arrived_ms is None and d < cfg.vehicle.navigation.acceptance_radius_m:
                arrived_ms = m.time_boot_ms
                phases["arrived"] = time.monotonic() - t0
            if arrived_ms is not None and m.time_boot_ms - arrived_ms >= hold_s * 1e3:
                break
        assert arrived_ms is not None, f"never within 5 m on the estimate: {est[-5:]}"
        assert est[-1][0] * 1e3 - arrived_ms >= hold_s * 1e3, "hold window not completed"
        hold = [d for t, d in est if t * 1e3 >= arrived_ms]
        radius = cfg.vehicle.navigation.loiter_radius_m
        assert max(hold) <= 2.0 * radius, max(hold)
        assert sum(hold) / len(hold) <= radius, sum(hold) / len(hold)
    finally:
        if gcs is not None:
            gcs.close()
        phases["held"] = time.monotonic() - t0
        codes = system.stop()
        print("wall-clock phases (s from the start):",
              ", ".join(f"{k} {v:.0f}" for k, v in phases.items()))
    ap_err, sitl_err = system.autopilot_log.read_text(), system.sitl_log.read_text()
    assert codes.autopilot == 0 and "stopped cleanly" in ap_err, ap_err[-3000:]
    assert codes.sitl == 0 and "stopped cleanly" in sitl_err, sitl_err[-3000:]
    assert "on the sim clock" in ap_err
    flown = {"los-pid": "waypoint-los-pid", "rdo-mpc": "rdo-mpc",
             None: cfg.vehicle.navigation.controller}[controller]
    assert f"controller {flown}" in ap_err, ap_err[:2000]  # the one the test meant to fly
    # The truth agrees: the boat really is on station (the estimate is within a few metres).
    rows = _truth(tmp_path / "truth.csv")
    t_arr = system.clock_start_s() + arrived_ms * 1e-3  # boot time counts from the clock start
    on_station = [r for r in rows if t_arr <= r["t_s"] <= t_arr + hold_s]
    assert len(on_station) >= 0.9 * hold_s / 0.5
    dist = [math.hypot(r["x_m"] - target_ned[0], r["y_m"] - target_ned[1]) for r in on_station]
    assert max(dist) <= 2.0 * radius, max(dist)
    assert sum(dist) / len(dist) <= radius, sum(dist) / len(dist)
    print(f"station keeping over {hold_s:g} s: estimate max {max(hold):.1f} m, mean "
          f"{sum(hold) / len(hold):.1f} m; truth max {max(dist):.1f} m, mean "
          f"{sum(dist) / len(dist):.1f} m from the point")
    # both processes wrote candump logs that python-can reads back
    for name in ("sitl.log", "autopilot.log"):
        with can.LogReader(tmp_path / name) as r:
            frames = list(r)
        assert len(frames) > 100, name
