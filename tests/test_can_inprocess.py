"""The plant node and the autopilot's CAN hardware composed on an in-process ``virtual`` bus.

No clock: the plant is stepped by the test, the autopilot's side reads the simulation time off
the bus. Named so that ``pytest -k "can or bus or e2e or watchdog"`` selects them.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from autopilot.can_io import CanIO
from autopilot.messages import ActuatorCommand
from drivers.can_bus import CanEndpoint, VirtualBusConfig, open_bus
from drivers.can_config import load_can_config, resolve_dbc
from drivers.can_dbc import load_database
from drivers.measurements import GnssFix, HeadingMeasurement, YawRateMeasurement
from sitl.can_config import DEFAULT_SITL_CAN_CONFIG_PATH, load_sitl_can_config
from sitl.inprocess import CAN_SITL_CONFIG_PATH, InProcessCanPlant
from sitl.plant_process import PlantNode

ROOT = Path(__file__).resolve().parent.parent


def _pair(cfg, channel: str, **node_kw):
    bus = VirtualBusConfig(interface="virtual", channel=channel)
    sitl_cfg = load_sitl_can_config(DEFAULT_SITL_CAN_CONFIG_PATH).model_copy(
        update={"bus": bus})
    db = load_database(resolve_dbc(DEFAULT_SITL_CAN_CONFIG_PATH, sitl_cfg.dbc))
    node = PlantNode(cfg, sitl_cfg, db, CanEndpoint(open_bus(bus)), **node_kw)
    ap_cfg = load_can_config(CAN_SITL_CONFIG_PATH).model_copy(update={"bus": bus})
    io = CanIO(ap_cfg, CAN_SITL_CONFIG_PATH, endpoint=CanEndpoint(open_bus(bus)))
    return node, io


def test_can_late_measurements_keep_their_time_of_validity(cfg):
    """The sensors deliver heading 0.05 s and yaw rate 0.01 s after their time of validity
    (config/explorer.yaml sensors.*.latency_s): decoded on the autopilot's side, each carries
    the validity time the sensor stamped (to the 0.1 ms of System Time), not its arrival."""
    node, io = _pair(cfg, "t-late", seed=4, env_enabled=False)
    sent: list = []
    poll = node.sensors.poll

    def recording_poll(t_s, truth):
        out = poll(t_s, truth)
        sent.extend(out)
        return out

    node.sensors.poll = recording_poll
    got = []
    try:
        for _ in range(60):  # 3 s
            node.step()
            assert io.now() == pytest.approx(node.t_s, abs=1e-4)  # the clock is the plant's
            got.extend(io.poll())
        for kind in (HeadingMeasurement, YawRateMeasurement):
            s = [m for m in sent if isinstance(m, kind)]
            g = [m for m in got if isinstance(m, kind)]
            assert len(s) > 20 and len(g) == len(s), kind.__name__
            for a, b in zip(s, g, strict=True):
                assert b.t_s == pytest.approx(a.t_s, abs=1e-4)
        gs = [m for m in got if isinstance(m, GnssFix)]
        assert len(gs) >= 10
        head = [m for m in got if isinstance(m, HeadingMeasurement)]
        # and they really arrived late: the arrival clock was ahead of t_s by the latency
        assert all(h.t_s < node.t_s for h in head)
        assert node.can_sensors.too_late == 0
    finally:
        io.close()
        node.endpoint.close()


def test_can_io_commands_reach_the_drives_with_the_arm_flag(cfg):
    node, io = _pair(cfg, "t-cmd", env_enabled=False)
    try:
        node.step()
        t = io.now()
        assert t == pytest.approx(node.t_s, abs=1e-4)
        cmd = ActuatorCommand(t, 2000.0, 1500.0, 0.1, -0.1)
        io.send(t, cmd, armed=False)
        for _ in range(10):
            node.step()
            io.now()
        sp = node.drives.setpoints(node.t_s)
        assert not sp.enabled and sp.thrust_port_N == 0.0 and not sp.watchdog_tripped
        io.send(node.t_s, cmd, armed=True)
        for _ in range(10):
            node.step()
            io.now()
        sp = node.drives.setpoints(node.t_s)
        assert sp.enabled
        assert sp.thrust_port_N == pytest.approx(2000.0, abs=2.0)  # wire resolution
        assert sp.thrust_stbd_N == pytest.approx(1500.0, abs=2.0)
        assert sp.rudder_port_rad == pytest.approx(0.1, abs=1e-3)
        # the command frames go at the driver's 20 Hz whatever the tick rate: one per 0.05 s
        n0, t0 = io.thrusters.commands_sent, node.t_s
        for _ in range(10):
            node.step()
            io.now()
        expected = (node.t_s - t0) / 0.05
        assert expected - 1 <= io.thrusters.commands_sent - n0 <= expected + 1
        assert io.health()["thrusters_ok"]
    finally:
        io.close()
        node.endpoint.close()


def test_can_io_reports_the_drives_stale_when_their_status_stops(cfg):
    node, io = _pair(cfg, "t-stale", env_enabled=False)
    try:
        for _ in range(20):
            node.step()
            io.now()
        assert io.health()["thrusters_ok"]
        # the drives go silent (status frames no longer sent), the sensors and clock go on
        node.drives._send = lambda msg: None
        for _ in range(8):  # 0.4 s > status_timeout_s 0.3 s
            node.step()
            io.now()
        h = io.health()
        assert not h["thrusters_ok"] and "stale" in h["thrusters"]
    finally:
        io.close()
        node.endpoint.close()


def test_can_io_refuses_a_clock_going_backwards(cfg):
    node, io = _pair(cfg, "t-back", env_enabled=False)
    other = None
    try:
        for _ in range(5):
            node.step()
        io.now()
        # a second plant starts on the same bus: its System Time restarts at 0
        other, _ = _pair(cfg, "t-back", env_enabled=False)
        with pytest.raises(RuntimeError, match="bus clock went back"):
            io.now()
    finally:
        io.close()
        node.endpoint.close()
        if other is not None:
            other.endpoint.close()


def test_can_inprocess_plant_follows_the_wall_clock(cfg):
    wall = [0.0]
    io = InProcessCanPlant(cfg, env_enabled=False, speedup=5.0, wall=lambda: wall[0])
    try:
        assert io.now() == pytest.approx(0.0)
        wall[0] = 0.2  # 1 s of simulation at 5x: 20 steps of 0.05 s
        assert io.now() == pytest.approx(1.0, abs=1e-4)
        assert io.plant.t_s == pytest.approx(1.0, abs=1e-9)
        assert any(isinstance(m, YawRateMeasurement) for m in io.poll())
    finally:
        io.close()


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (["--speedup", "0"], "--speedup must be in"),
        (["--speedup", "nan"], "--speedup must be in"),
        (["--step-s", "0.5"], "--step-s must be in"),
        (["--duration-s", "-1"], "--duration-s must be a positive"),
        (["--gateway-port", "0"], "--gateway-port must be in"),
        (["--config", "/nonexistent.yaml"], "cannot read config"),
        (["--bus", "socketcan"], "expected INTERFACE:ARGUMENTS"),
        (["--bus", "remote:port"], "the port must be a number"),
        (["--bus", "socketcan:can 0"], "--bus: channel: String should match"),
        (["--calm", "--no-waves"], "--calm and --no-waves exclude each other"),
    ],
)
def test_can_usv_sitl_run_bad_arguments_exit_2(args, phrase, capsys):
    from sitl.sitl_cli import main

    assert main(["run", *args]) == 2
    assert phrase in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (["--candump", "x.log"], "need --can"),
        (["--gateway-port", "5000"], "need --can"),
        (["--bus", "socketcan:vcan0"], "need --can"),
        (["--can", str(ROOT / "config" / "can.yaml"), "--gateway-port", "5000"],
         "--gateway-port needs bus.interface 'remote'"),
        (["--can", str(ROOT / "config" / "can.yaml"), "--bus", "kvaser:0"],
         "unknown interface 'kvaser'; allowed: socketcan:CHANNEL"),
        (["--can", str(ROOT / "config" / "can_sitl.yaml"), "--bus", "socketcan:vcan0",
          "--gateway-port", "5000"], "--gateway-port needs --bus, got 'socketcan'"),
        (["--can", str(ROOT / "config" / "can_sitl.yaml"), "--bus", "remote:10.0.0.1:5000"],
         "host must be a loopback address"),
    ],
)
def test_can_usv_autopilot_bad_can_arguments_exit_2(tmp_path, args, phrase, capsys):
    from autopilot.main import main

    assert main(["--state-dir", str(tmp_path / "s"), *args]) == 2
    assert phrase in capsys.readouterr().err


def test_can_usv_sitl_run_refuses_a_gateway_port_on_another_bus(tmp_path, capsys):
    import yaml

    from sitl.sitl_cli import main

    data = yaml.safe_load(DEFAULT_SITL_CAN_CONFIG_PATH.read_text())
    data["bus"] = {"interface": "virtual", "channel": "x"}
    cfg = tmp_path / "sitl_can.yaml"
    cfg.write_text(yaml.safe_dump(data))
    cfg.with_name("explorer.dbc").write_bytes(
        (DEFAULT_SITL_CAN_CONFIG_PATH.parent / "explorer.dbc").read_bytes())
    assert main(["run", "--can-config", str(cfg), "--gateway-port", "5000"]) == 2
    assert "--gateway-port needs bus.interface 'remote'" in capsys.readouterr().err
