"""The start-up beacon (autopilot/startup_beacon.py): while the autopilot prepares (a first
start compiles the RDO-MPC's kernels for 20-60 s) a ground station hears MAV_STATE_BOOT
heartbeats and a STATUSTEXT saying what it is doing, as ArduPilot's scheduler delay callback
gives; a short preparation sends nothing."""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav_all

import autopilot.main as ap_main
from autopilot.startup_beacon import SEVERITY_INFO, StartupBeacon

M = mav_all
WAIT_S = 10.0  # an upper bound on a wait (a shared machine can be slow); never a pass condition


class Recorder:
    """``send`` for the beacon: records what it is given; ``fail`` makes it raise."""

    def __init__(self, fail: bool = False) -> None:
        self.sent: list[tuple[str, object]] = []
        self.fail = fail
        self.lock = threading.Lock()

    def send(self, msg) -> None:
        if self.fail:
            raise OSError("link down")
        with self.lock:
            self.sent.append(msg)

    def kinds(self) -> list[str]:
        with self.lock:
            return [m[0] for m in self.sent]


def _beacon(rec: Recorder, **kw) -> StartupBeacon:
    return StartupBeacon(rec.send, lambda: ("hb", None),
                         lambda sev, text: [("text", (sev, text))], "Initialising: test", **kw)


def _until(pred, timeout: float = WAIT_S) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


def test_a_short_preparation_sends_nothing():
    rec = Recorder()
    b = _beacon(rec, quiet_s=30.0)
    with b:
        # a body that ends well before quiet_s (the time given lets a beacon that did not wait
        # send: test_a_long_preparation_beacons_until_it_ends shows the same beacon does)
        time.sleep(0.3)
    assert rec.sent == []
    assert (b.heartbeats_sent, b.texts_sent, b.error) == (0, 0, None)


def test_a_long_preparation_beacons_until_it_ends():
    rec = Recorder()
    b = _beacon(rec, quiet_s=0.05, heartbeat_period_s=0.05, text_period_s=0.2)
    with b:
        assert _until(lambda: rec.kinds().count("hb") >= 4 and rec.kinds().count("text") >= 2)
    n = len(rec.sent)
    kinds = rec.kinds()
    # the announcement first, then heartbeats; the text repeats less often than the heartbeat
    assert kinds[0] == "text" and kinds[1] == "hb"
    assert kinds.count("text") < kinds.count("hb")
    assert all(m == ("text", (SEVERITY_INFO, "Initialising: test")) for m in rec.sent
               if m[0] == "text")
    assert (b.heartbeats_sent, b.texts_sent) == (kinds.count("hb"), kinds.count("text"))
    # joined on exit: nothing more goes out afterwards
    time.sleep(0.2)
    assert len(rec.sent) == n


def test_a_failing_link_stops_the_beacon_not_the_preparation():
    rec = Recorder(fail=True)
    b = _beacon(rec, quiet_s=0.01)
    with b:
        assert _until(lambda: b.error is not None)
    assert isinstance(b.error, OSError) and "link down" in str(b.error)


@pytest.mark.parametrize("kw, phrase", [
    ({"quiet_s": 0.0}, "quiet_s"), ({"quiet_s": -1.0}, "quiet_s"),
    ({"heartbeat_period_s": float("nan")}, "heartbeat_period_s"),
    ({"text_period_s": float("inf")}, "text_period_s"), ({"quiet_s": "1"}, "quiet_s"),
])
def test_bad_periods_are_refused(kw, phrase):
    with pytest.raises(ValueError, match=phrase):
        _beacon(Recorder(), **kw)


def test_no_message_is_refused():
    with pytest.raises(ValueError, match="message"):
        StartupBeacon(Recorder().send, lambda: None, lambda s, t: [], "")


def test_usv_autopilot_beacons_while_its_controller_builds(tmp_path, monkeypatch):
    """The autopilot on its default kind of link (udpout to the station): while the controller
    is being built (held here until the station has heard the beacon, as a compile would hold
    it), the station receives MAV_STATE_BOOT heartbeats with the vehicle's identity and the
    STATUSTEXT naming the controller; once built, the vehicle's own heartbeat is STANDBY."""
    station = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                         source_component=190)
    station.mav = mav_all.MAVLink(station, srcSystem=255, srcComponent=190)
    station.mav.robust_parsing = True
    port = station.port.getsockname()[1]
    heard: list = []

    def listen_until(pred, timeout: float = WAIT_S) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = station.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_srcSystem() == 1:
                heard.append(m)
                if pred():
                    return True
        return False

    def boot_beats() -> list:
        return [m for m in heard if m.get_type() == "HEARTBEAT"
                and m.system_status == M.MAV_STATE_BOOT]

    def texts() -> list[str]:
        return [m.text for m in heard if m.get_type() == "STATUSTEXT"]

    real = ap_main.make_mission_controller
    during: dict = {}

    def slow_build(*a, **kw):
        during["ok"] = listen_until(lambda: len(boot_beats()) >= 2 and texts())
        return real(*a, **kw)

    monkeypatch.setattr(ap_main, "make_mission_controller", slow_build)
    args = ap_main.build_parser().parse_args(
        ["--mavlink", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path / "state"),
         "--controller", "los-pid"])
    logs: list[str] = []
    runner = ap_main.VehicleRunner(args, log=logs.append)
    try:
        assert during.get("ok"), f"the station heard no boot beacon: {heard}"
        hb = boot_beats()[0]
        assert hb.type == M.MAV_TYPE_SURFACE_BOAT
        assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.get_srcComponent() == 1 and hb.custom_mode == 4  # HOLD, as after the start
        assert "Initialising: building the los-pid" in texts()
        assert any("boot heartbeat(s)" in line and "los-pid" in line for line in logs), logs
        # the beacon has stopped: the vehicle's own heartbeats follow, in STANDBY, and no boot
        # heartbeat comes after the first of them (one socket: loopback keeps the order)
        stop = threading.Event()
        th = threading.Thread(target=runner.run, args=(stop.is_set,), daemon=True)
        th.start()

        def standby() -> list[int]:
            return [i for i, m in enumerate(heard) if m.get_type() == "HEARTBEAT"
                    and m.system_status == M.MAV_STATE_STANDBY]
        try:
            assert listen_until(lambda: len(standby()) >= 2), "no STANDBY heartbeats"
            last_boot = max(i for i, m in enumerate(heard) if m.get_type() == "HEARTBEAT"
                            and m.system_status == M.MAV_STATE_BOOT)
            assert last_boot < standby()[0]
            # and the station is told that the preparation is over
            assert listen_until(lambda: any(t.startswith("Ready: the los-pid built in ")
                                            for t in texts())), texts()
        finally:
            stop.set()
            th.join(timeout=5)
    finally:
        runner.close()
        station.close()
