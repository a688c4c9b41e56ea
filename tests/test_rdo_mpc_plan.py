"""What the RDO-MPC planned (autopilot/control/rdo_mpc.py ``planned_wrench``,
``predicted_errors``): the diagnostic that sitl.mission_oracle.rdo_mpc_run's prediction check
sets against the plant."""

from __future__ import annotations

import numpy as np

from autopilot.messages import VesselState
from autopilot.mission_mpc import MpcMissionController
from autopilot.trajectory import Trajectory
from autopilot.vehicle.geo import GeoOrigin

SPEED_M_S = 3.0


def _mpc(cfg):
    h = cfg.vehicle.home
    return MpcMissionController(cfg, None, GeoOrigin(h.latitude_deg, h.longitude_deg)).mpc


def _straight_north() -> Trajectory:
    t = np.arange(0.0, 30.0, 0.1)
    z = np.zeros_like(t)
    return Trajectory(t, {"x_m": SPEED_M_S * t, "y_m": z, "psi_rad": z,
                          "u_m_s": np.full_like(t, SPEED_M_S), "v_m_s": z, "r_rad_s": z,
                          "u_dot_m_s2": z, "r_dot_rad_s2": z})


def test_the_planned_wrench_starts_with_the_demand_and_keeps_the_rate_limits(cfg):
    """2 m to starboard of a straight reference, 8° off its heading and drifting: the plan's
    first period is the demand sent, each later period moves by at most the tracking rates
    (the compensation held), and it turns back (τ_r changes sign over the horizon or moves by
    more than one period's rate)."""
    mpc = _mpc(cfg)
    ref = _straight_north()
    assert mpc.planned_wrench() is None and mpc.predicted_errors() is None
    out = None
    for k in range(6):
        t = 0.1 * k
        st = VesselState(t, SPEED_M_S * t, 2.0 + 0.05 * k, np.radians(8.0), SPEED_M_S, 0.2,
                         0.02)
        out = mpc.step(t, st, ref, None)
    assert abs(out.status["tau_comp_r_Nm"]) > 1.0  # the compensation is in the total
    plan = mpc.planned_wrench()
    assert plan.shape == (mpc.horizon_np, 2) and np.isfinite(plan).all()
    assert out.status["total_projected"] is False
    assert np.allclose(plan[0], [out.demand.tau_u_N, out.demand.tau_r_Nm], atol=1e-6)
    rates = np.array([cfg.limits.tau_u_rate_N_s, 6800.0]) * 0.1  # guidance.yaml's τ_r rate
    steps = np.abs(np.diff(plan, axis=0))
    assert np.all(steps <= rates + 1e-6)
    assert np.ptp(plan[:, 1]) > rates[1]
    pred = mpc.predicted_errors()
    assert pred.shape == (mpc.horizon_np, 3)
    # one period ahead the errors are near today's: y_e about 2 m, ψ_e about 8°
    assert abs(pred[0, 2] - np.radians(8.0)) < np.radians(1.0) and 1.0 < abs(pred[0, 1]) < 3.0
