"""Link loss on the thruster bus, both ends, on a clock passed in: the drives' watchdog zeroes
thrust within its period after commands stop; the driver reports a fault within its period
after status stops (missing, stale, watchdog tripped, fault bits)."""

from __future__ import annotations

import itertools
import math

import pytest

from drivers.can_bus import CanEndpoint, VirtualBusConfig, open_bus
from drivers.can_dbc import load_database
from drivers.thruster_can import (
    AutopilotState,
    DriveFault,
    ThrusterDriver,
    ThrusterDriverConfig,
    decode_heartbeat,
)
from sitl.can_drives import SimDrivesConfig, SimulatedDrives

DT_S = 0.01  # the loop step of these simulated runs


@pytest.fixture(scope="module")
def db():
    return load_database()


class Link:
    """Driver and drives on one in-process virtual bus, with a switch to cut either way."""

    def __init__(self, db, channel, watchdog_s=0.25, status_timeout_s=0.3):
        self.a = CanEndpoint(open_bus(VirtualBusConfig(interface="virtual", channel=channel)))
        self.b = CanEndpoint(open_bus(VirtualBusConfig(interface="virtual", channel=channel)))
        self.commands_on = True
        self.status_on = True
        self.driver = ThrusterDriver(ThrusterDriverConfig(status_timeout_s=status_timeout_s),
                                     db, self._send_a, start_s=0.0)
        self.drives = SimulatedDrives(SimDrivesConfig(watchdog_period_s=watchdog_s), db,
                                      self._send_b, start_s=0.0)
        self.heartbeats = []

    def _send_a(self, msg):
        if self.commands_on:
            self.a.send(msg)

    def _send_b(self, msg):
        if self.status_on:
            self.b.send(msg)

    def step(self, t_s, thrust_N=3000.0, enable=True):
        self.driver.tick(t_s, thrust_N, -thrust_N / 2, 0.1, -0.1, enable)
        for m in self.b.poll():
            if m.arbitration_id == 0x18FF1220:
                self.heartbeats.append(m)
            self.drives.handle(m, t_s)
        sp = self.drives.setpoints(t_s)
        self.drives.publish_status(t_s, sp.thrust_port_N, sp.thrust_stbd_N,
                                   sp.rudder_port_rad, sp.rudder_stbd_rad)
        for m in self.a.poll():
            self.driver.handle(m, t_s)
        return sp

    def close(self):
        self.a.close()
        self.b.close()


def _t(k):
    return round(k * DT_S, 9)


def test_watchdog_drives_zero_thrust_within_period_after_commands_stop(db):
    link = Link(db, "wd-cmd", watchdog_s=0.25)
    try:
        k = 0
        while _t(k) < 1.0:
            sp = link.step(_t(k))
            k += 1
        assert sp.thrust_port_N == pytest.approx(3000.0) and sp.enabled
        assert sp.thrust_stbd_N == pytest.approx(-1500.0)
        last_valid = link.drives._last_valid_s
        link.commands_on = False
        while True:
            sp = link.step(_t(k))
            if sp.thrust_port_N == 0.0 and sp.thrust_stbd_N == 0.0:
                break
            assert _t(k) < last_valid + 0.25, "thrust still on after the watchdog period"
            k += 1
        t_zero = _t(k)
        # Zero within the period, and not before it (the last frame was valid).
        assert last_valid + 0.25 - 1e-9 <= t_zero <= last_valid + 0.25 + DT_S
        assert sp.watchdog_tripped and not sp.enabled
        assert sp.rudder_port_rad == pytest.approx(math.radians(5.7), abs=math.radians(0.06))
        # The drives report the trip; the driver sees it (status still flows).
        for _ in range(10):
            link.step(_t(k))
            k += 1
        health = link.driver.health(_t(k))
        assert not health.ok
        assert "watchdog_tripped" in health.reasons["port"]
        assert "watchdog_tripped" in health.reasons["stbd"]
        # Commands return: thrust comes back on the first valid frame after the resync.
        link.commands_on = True
        t_back = None
        for _ in range(30):
            sp = link.step(_t(k))
            if sp.thrust_port_N > 0:
                t_back = _t(k)
                break
            k += 1
        assert t_back is not None and not sp.watchdog_tripped
        # The driver's counter ran on while frames were cut: the drives rejected the first
        # one back as "skipped" and accepted the next.
        assert link.drives.e2e_counts.skipped == 1
    finally:
        link.close()


def test_watchdog_disable_flag_zeroes_thrust(db):
    link = Link(db, "wd-enable")
    try:
        for k in range(20):
            sp = link.step(_t(k), enable=False)
        assert sp.thrust_port_N == 0.0 and not sp.enabled and not sp.watchdog_tripped
    finally:
        link.close()


def test_watchdog_before_first_command_thrust_is_zero(db):
    drives = SimulatedDrives(SimDrivesConfig(), db, send=lambda m: None, start_s=0.0)
    sp = drives.setpoints(0.0)
    assert sp.watchdog_tripped and sp.thrust_port_N == 0.0 and sp.thrust_stbd_N == 0.0


def test_watchdog_period_is_bounded_by_config():
    with pytest.raises(ValueError, match=r"less than or equal to 0.3"):
        SimDrivesConfig(watchdog_period_s=0.31)
    with pytest.raises(ValueError, match=r"greater than 0"):
        SimDrivesConfig(watchdog_period_s=0.0)


def test_watchdog_driver_fault_within_period_after_status_stops(db):
    link = Link(db, "wd-status", status_timeout_s=0.3)
    try:
        k = 0
        while _t(k) < 1.0:
            link.step(_t(k))
            k += 1
        assert link.driver.health(_t(k)).ok
        last_status = {d: link.driver.status(d).t_s for d in ("port", "stbd")}
        link.status_on = False
        while link.driver.health(_t(k)).ok:
            assert _t(k) < max(last_status.values()) + 0.3, "no fault after the timeout"
            link.step(_t(k))
            k += 1
        t_fault = _t(k)
        health = link.driver.health(t_fault)
        assert health.reasons == {"port": ("stale",), "stbd": ("stale",)}
        assert max(last_status.values()) + 0.3 - 1e-9 <= t_fault
        assert t_fault <= max(last_status.values()) + 0.3 + DT_S
    finally:
        link.close()


def test_watchdog_driver_reports_missing_and_fault_bits(db):
    sent = []
    driver = ThrusterDriver(ThrusterDriverConfig(), db, sent.append, start_s=10.0)
    assert driver.health(10.1).reasons == {"port": ("waiting",), "stbd": ("waiting",)}
    assert driver.health(10.3).reasons == {"port": ("missing",), "stbd": ("missing",)}
    drives = SimulatedDrives(SimDrivesConfig(), db, sent.append, start_s=10.0)
    drives.faults["stbd"] = DriveFault.OVERTEMPERATURE
    drives.publish_status(10.3, 0.0, 0.0, 0.0, 0.0)
    for m in sent:
        driver.handle(m, 10.3)
    h = driver.health(10.31)
    assert h.reasons["stbd"] == ("watchdog_tripped", "fault:OVERTEMPERATURE")
    assert h.reasons["port"] == ("watchdog_tripped",)


def test_watchdog_driver_sends_at_fixed_rate_without_bursts(db):
    sent = []
    driver = ThrusterDriver(ThrusterDriverConfig(command_period_s=0.05), db, sent.append,
                            start_s=0.0)
    times = []
    for k in range(200):  # 2 s at 100 Hz ticks
        if driver.tick(k * 0.01, 0.0, 0.0, 0.0, 0.0, True):
            times.append(round(k * 0.01, 6))
    assert len(times) == 40
    assert all(abs((b - a) - 0.05) < 1e-6 for a, b in itertools.pairwise(times))
    # A late tick (loop stalled 0.3 s) sends one frame, not six.
    n = len(sent)
    assert driver.tick(2.3, 0.0, 0.0, 0.0, 0.0, True)
    assert not driver.tick(2.31, 0.0, 0.0, 0.0, 0.0, True)
    assert len(sent) == n + 1
    assert [m.data[1] & 0xF for m in sent[:17]] == [*range(16), 0]
    # Heartbeat at its own period.
    assert driver.send_heartbeat(0.0, True, AutopilotState.ACTIVE, 3)
    assert not driver.send_heartbeat(0.5, True, AutopilotState.ACTIVE, 3)
    assert driver.send_heartbeat(1.0, True, AutopilotState.ACTIVE, 3)
    hb = decode_heartbeat(db, bytes(sent[-1].data))
    assert hb.state == AutopilotState.ACTIVE and hb.overrun_count == 3 and hb.uptime_s == 1
