"""Actuators: commanded vs actual thrust and rudder angle, exact lag/slew, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.messages import ActuatorCommand
from sitl.actuators import Actuators, lag_rate_profile, slew_profile


def _cmd(tp=0.0, ts=0.0, dp=0.0, ds=0.0):
    return ActuatorCommand(t_s=0.0, thrust_port_N=tp, thrust_stbd_N=ts, rudder_port_rad=dp,
                           rudder_stbd_rad=ds)


def _euler(t0, tc, tau, rate, s, n=200_000):
    """Fine explicit integration of Ṫ = sat((tc − T)/τ, ±rate) as a reference."""
    t, dt = t0, s / n
    for _ in range(n):
        t += dt * min(max((tc - t) / tau, -rate), rate)
    return t


@pytest.mark.parametrize(("t0", "tc", "s"), [(0.0, 500.0, 0.4), (0.0, 6000.0, 0.7),
                                              (3000.0, -4000.0, 2.5), (100.0, 90.0, 1.0)])
def test_lag_rate_profile_is_the_exact_solution(t0, tc, s):
    assert lag_rate_profile(t0, tc, 0.3, 4000.0, s) == pytest.approx(
        _euler(t0, tc, 0.3, 4000.0, s), abs=0.05)


def test_slew_profile_moves_at_rate_then_stops():
    assert slew_profile(0.0, 0.5, 0.2, 1.0) == pytest.approx(0.2)
    assert slew_profile(0.0, 0.5, 0.2, 5.0) == 0.5
    assert slew_profile(0.3, -0.1, 0.2, 1.0) == pytest.approx(0.1)


def test_first_order_lag_time_constant(cfg):
    act = Actuators(cfg.thrusters)
    tau = cfg.thrusters.time_constant_s
    small = 0.5 * cfg.thrusters.thrust_rate_limit_N_s * tau  # inside the linear band
    act.command(_cmd(small, small))
    for _ in range(round(tau / 0.01)):
        act.advance(0.01)
    assert act.thrust_port_N == pytest.approx(small * (1 - math.exp(-1)), rel=1e-9)


def test_rate_limit_binds_for_large_steps(cfg):
    act = Actuators(cfg.thrusters)
    act.command(_cmd(cfg.thrusters.max_forward_thrust_N, 0.0))
    act.advance(0.1)
    assert act.thrust_port_N == pytest.approx(0.1 * cfg.thrusters.thrust_rate_limit_N_s)
    assert act.commanded[0] == cfg.thrusters.max_forward_thrust_N


def test_limits_are_never_exceeded_on_random_commands(cfg):
    th = cfg.thrusters
    rng = np.random.default_rng(2)
    act = Actuators(th)
    prev = np.array(act.actual)
    for _ in range(5000):
        tp, ts = rng.uniform(-3 * th.max_reverse_thrust_N, 3 * th.max_forward_thrust_N, 2)
        dp, ds = rng.uniform(-2.0, 2.0, 2)
        act.command(_cmd(tp, ts, dp, ds))
        h = float(rng.choice([0.01, 0.05, 0.2]))
        mid = act.advance(h)
        now = np.array(act.actual)
        for vals in (mid, now):
            assert -th.max_reverse_thrust_N <= vals[0] <= th.max_forward_thrust_N
            assert -th.max_reverse_thrust_N <= vals[1] <= th.max_forward_thrust_N
            assert abs(vals[2]) <= th.rudder_max_angle_rad
            assert abs(vals[3]) <= th.rudder_max_angle_rad
        assert np.all(np.abs(now[:2] - prev[:2]) <= th.thrust_rate_limit_N_s * h + 1e-9)
        assert np.all(np.abs(now[2:] - prev[2:]) <= th.rudder_max_rate_rad_s * h + 1e-12)
        prev = now
    act.command(_cmd(1e9, 0.0))
    assert act.saturated


@pytest.mark.parametrize("field", ["thrust_port_N", "thrust_stbd_N", "rudder_port_rad",
                                   "rudder_stbd_rad"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_commands_raise_naming_the_field(cfg, field, bad):
    kw = {"thrust_port_N": 0.0, "thrust_stbd_N": 0.0, "rudder_port_rad": 0.0,
          "rudder_stbd_rad": 0.0, field: bad}
    with pytest.raises(ValueError, match=field):
        Actuators(cfg.thrusters).command(ActuatorCommand(t_s=0.0, **kw))


def test_command_type_and_reset_are_checked(cfg):
    act = Actuators(cfg.thrusters)
    with pytest.raises(TypeError, match="ActuatorCommand"):
        act.command((1.0, 2.0, 0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rudder_port_rad"):
        act.reset(rudder_port_rad=1.0)
    act.reset(thrust_port_N=2000.0, thrust_stbd_N=-1000.0)
    assert act.actual == (2000.0, -1000.0, 0.0, 0.0) and act.at_setpoint
