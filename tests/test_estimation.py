"""Navigation filter (autopilot/estimation): model functions, late fusion, gating, health."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from autopilot.estimation import NavigationFilter, model
from autopilot.gnc import wrap_pi
from autopilot.messages import AppliedWrench, VesselState
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vessel import HullParams, current_load, nu_dot_decoupled
from drivers.measurements import GnssFix, GnssFixType, HeadingMeasurement, YawRateMeasurement
from sitl.sensors import SensorSuite

ORIGIN = GeoOrigin(31.2, 120.2)


def _fix(t: float, n: float, e: float, vn: float = 2.0, ve: float = 0.0) -> GnssFix:
    lat, lon = ORIGIN.to_geodetic(n, e)
    return GnssFix(t_s=t, lat_deg=lat, lon_deg=lon, sog_m_s=math.hypot(vn, ve),
                   cog_rad=math.atan2(ve, vn), fix_type=GnssFixType.FIX_3D, satellites_used=12,
                   hdop=0.9, eph_m=1.8, sigma_sog_m_s=0.05, sigma_cog_rad=0.05)


def _straight_line(duration_s: float, psi: float = 0.0, u: float = 2.0):
    """Noise-free measurements of a boat on a straight line at u along ψ."""
    ms = []
    c, s = math.cos(psi), math.sin(psi)
    for k in range(round(duration_s * 20)):
        t = k * 0.05
        ms.append(YawRateMeasurement(t_s=t, yaw_rate_rad_s=0.0, sigma_rad_s=0.005))
        if k % 2 == 0:
            ms.append(HeadingMeasurement(t_s=t, heading_rad=float(wrap_pi(psi)), sigma_rad=0.01))
        if k % 4 == 0:
            ms.append(_fix(t, u * t * c, u * t * s, u * c, u * s))
    return ms


def test_jacobians_match_finite_differences(cfg):
    nf = NavigationFilter(cfg, ORIGIN)
    noise = nf._noise
    kin = model.KineticParams.from_hull(HullParams.from_config(cfg.vessel))
    rng = np.random.default_rng(4)
    scale = np.array([50, 50, 2, 2, 0.5, 0.2, 0.01, 1, 1, 0.5, 0.5, 0.05, 0.1, 0.2])
    n = model.DIM_X
    for _ in range(20):
        x = rng.normal(size=n) * scale
        tau = rng.normal(size=3) * np.array([5000.0, 500.0, 20000.0])
        f = model.f_jacobian(x, 0.05, noise)
        fk = model.f_jacobian_kinetic(x, 0.05, noise, kin, tau)
        h_v = model.H_gnss_velocity(x)
        num_f = np.zeros((n, n))
        num_fk = np.zeros((n, n))
        num_h = np.zeros((2, n))
        for i in range(n):
            dx = np.zeros(n)
            dx[i] = 1e-6
            d = model.fx(x + dx, 0.05, noise) - model.fx(x - dx, 0.05, noise)
            d[2] = wrap_pi(d[2])
            num_f[:, i] = d / 2e-6
            dk = (model.fx_kinetic(x + dx, 0.05, noise, kin, tau)
                  - model.fx_kinetic(x - dx, 0.05, noise, kin, tau))
            dk[2] = wrap_pi(dk[2])
            num_fk[:, i] = dk / 2e-6
            num_h[:, i] = (model.h_gnss_velocity(x + dx) - model.h_gnss_velocity(x - dx)) / 2e-6
        np.testing.assert_allclose(f, num_f, atol=1e-6)
        np.testing.assert_allclose(fk, num_fk, atol=1e-6)
        np.testing.assert_allclose(h_v, num_h, atol=1e-6)


def test_kinetic_model_is_the_plants_hull_law_in_a_current(cfg):
    """ν̇ of the filter equals the plant's law: Eq. 17 at the ground velocity plus the
    relative-velocity current load of autopilot.vessel (what sitl/plant.py integrates)."""
    hull = HullParams.from_config(cfg.vessel)
    kin = model.KineticParams.from_hull(hull)
    rng = np.random.default_rng(7)
    for _ in range(20):
        scale = np.array([50, 50, 2, 3, 0.5, 0.2, 0, 0, 0, 0.5, 0.5, 0, 0, 0])
        x = rng.normal(size=model.DIM_X) * scale
        tau = rng.normal(size=3) * np.array([5000.0, 500.0, 20000.0])
        c, s = math.cos(x[2]), math.sin(x[2])
        uc, vc = x[9] * c + x[10] * s, -x[9] * s + x[10] * c
        load = np.array(current_load(hull, uc, vc, x[3], x[4], x[5]))
        want = nu_dot_decoupled(hull, x[3:6], tau + load)
        got, _ = model.nu_dot_kinetic(kin, x, tau)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_heading_residual_wraps():
    assert model.heading_residual(np.array([math.radians(179.0)]),
                                  np.array([math.radians(-179.0)]))[0] == pytest.approx(
        math.radians(-2.0))


def test_uninitialised_then_valid(cfg):
    nf = NavigationFilter(cfg, ORIGIN)
    est = nf.estimate(0.0)
    assert not (est.xy_valid or est.heading_valid or est.velocity_valid)
    assert not est.health.healthy and "not initialised" in est.health.reason
    for m in _straight_line(5.0):
        nf.push(m)
    est = nf.estimate(5.0)
    assert est.xy_valid and est.heading_valid and est.velocity_valid
    assert est.health.healthy, est.health.reason
    assert est.state.x_m == pytest.approx(10.0, abs=1.0)
    assert est.state.u_m_s == pytest.approx(2.0, abs=0.05)


def test_push_and_estimate_reject_bad_input(cfg):
    nf = NavigationFilter(cfg, ORIGIN)
    with pytest.raises(TypeError, match="GnssFix, HeadingMeasurement, YawRateMeasurement or "
                                        "AppliedWrench"):
        nf.push(VesselState(0, 0, 0, 0, 0, 0, 0))
    nf.push(AppliedWrench(2.0, 100.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="older than the previous one"):
        nf.push(AppliedWrench(1.0, 100.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        nf.push(AppliedWrench(3.0, math.nan, 0.0, 0.0))
    nf.estimate(1.0)
    with pytest.raises(ValueError, match="backwards"):
        nf.estimate(0.5)
    with pytest.raises(ValueError, match="finite"):
        nf.estimate(float("nan"))
    with pytest.raises(TypeError, match="GeoOrigin"):
        NavigationFilter(cfg, None)


def test_late_measurements_fuse_at_their_own_time(cfg):
    """GNSS fixes pushed 0.25 s late (after the newer heading and rate samples were fused)
    give the same estimate as fusing everything in time-of-validity order."""
    suite = SensorSuite(cfg, ORIGIN, 11)
    polled: list[tuple[int, object]] = []  # (poll index, measurement)
    for k in range(400):
        t = k * 0.05
        truth = VesselState(t_s=t, x_m=2.0 * t * math.cos(0.01 * t), y_m=5.0 * math.sin(0.05 * t),
                            psi_rad=0.1, u_m_s=2.0, v_m_s=0.0, r_rad_s=0.0)
        polled += [(k, m) for m in suite.poll(t, truth)]
    # the GNSS fixes arrive 5 polls (0.25 s) after everything else of their poll
    arrivals: dict[int, list] = {}
    for k, m in polled:
        arrivals.setdefault(k + 5 if isinstance(m, GnssFix) else k, []).append(m)
    late = NavigationFilter(cfg, ORIGIN)
    pushed = []
    for k in range(400):
        for m in arrivals.get(k, []):
            late.push(m)
            pushed.append(m)
        b = late.estimate(k * 0.05)
    in_order = NavigationFilter(cfg, ORIGIN)
    for m in sorted(pushed, key=lambda m: m.t_s):
        in_order.push(m)
    a = in_order.estimate(399 * 0.05)
    assert late.replays > 50
    # the filter's own position (the output smoother depends on when estimate() was called)
    assert b.state.x_m - b.output_offset_x_m == pytest.approx(a.state.x_m - a.output_offset_x_m,
                                                              abs=1e-9)
    assert b.state.psi_rad == pytest.approx(a.state.psi_rad, abs=1e-12)
    assert b.state.u_m_s == pytest.approx(a.state.u_m_s, abs=1e-12)
    assert b.var_x_m2 == pytest.approx(a.var_x_m2, rel=1e-9)


def test_too_late_measurement_is_dropped_and_counted(cfg):
    nf = NavigationFilter(cfg, ORIGIN)
    for m in _straight_line(5.0):
        nf.push(m)
    nf.estimate(5.0)
    nf.push(HeadingMeasurement(t_s=5.0 - cfg.estimator.max_delay_s - 0.5, heading_rad=0.0,
                               sigma_rad=0.01))
    est = nf.estimate(5.0)
    assert est.health.late_dropped == 1


def test_heading_glitch_and_gnss_jump_are_rejected_and_counted(cfg):
    nf = NavigationFilter(cfg, ORIGIN)
    for m in _straight_line(10.0):
        nf.push(m)
    before = nf.estimate(10.0)
    nf.push(HeadingMeasurement(t_s=10.0, heading_rad=math.radians(30.0), sigma_rad=0.01))
    nf.push(_fix(10.0, 20.0 + 20.0, 0.0))
    after = nf.estimate(10.0)
    h = after.health
    assert h.rejected_heading == before.health.rejected_heading + 1
    assert h.rejected_gnss_position == before.health.rejected_gnss_position + 1
    assert h.heading_test_ratio > 1.0 and h.gnss_position_test_ratio > 1.0
    assert not h.healthy and "rejected" in h.reason
    assert after.state.psi_rad == pytest.approx(before.state.psi_rad, abs=1e-3)
    assert after.state.x_m == pytest.approx(before.state.x_m, abs=0.05)


def test_heading_across_the_wrap_does_not_jump(cfg):
    """A boat heading due south (ψ = ±π): the measurements flip between +179.9° and −179.9°
    and the estimate must stay at ±π, not average to 0."""
    nf = NavigationFilter(cfg, ORIGIN)
    for m in _straight_line(10.0, psi=math.pi - 1e-3):
        nf.push(m)
    for k in range(10):
        nf.push(HeadingMeasurement(t_s=10.0 + 0.1 * k, heading_rad=-math.pi + 1e-3 * (k % 3),
                                   sigma_rad=0.01))
    est = nf.estimate(11.0)
    assert abs(wrap_pi(est.state.psi_rad - math.pi)) < 0.01
    assert est.health.rejected_heading == 0


def test_outage_grows_covariance_and_health_reports_it(cfg):
    nf = NavigationFilter(cfg, ORIGIN)
    ms = [m for m in _straight_line(20.0) if not (isinstance(m, GnssFix) and m.t_s >= 10.0)]
    for m in ms:
        nf.push(m)
    eph = []
    for t in (10.0, 12.0, 15.0, 19.9):
        est = nf.estimate(t)
        eph.append(est.eph_m)
    assert all(b > a for a, b in itertools.pairwise(eph))
    assert not est.health.healthy and "no GNSS position" in est.health.reason
    assert est.health.time_since_gnss_s == pytest.approx(19.9 - 9.8, abs=0.01)


def test_wrench_history_is_bounded_and_an_old_wrench_falls_back_to_kinematic(cfg):
    """Wrenches come every tick; the filter keeps only those a prediction can still need, and
    one older than ``wrench_timeout_s`` is not used: the prediction is kinematic again."""
    nf = NavigationFilter(cfg, ORIGIN)
    for m in _straight_line(2.0):
        nf.push(m)
    nf.estimate(2.0)
    for k in range(2000):  # 200 s of ticks, no measurement after the first 2 s
        nf.push_wrench(AppliedWrench(2.0 + 0.1 * k, 1000.0, 0.0, 0.0))
    # WRENCH_HISTORY_S = 30 s of 0.1 s ticks, not 2000
    assert len(nf._in_t) <= 302
    nf2 = NavigationFilter(cfg, ORIGIN)
    for m in _straight_line(5.0):
        nf2.push(m)
    nf2.push_wrench(AppliedWrench(4.9, 1000.0, 0.0, 0.0))
    assert nf2.estimate(5.0).kinetic
    timeout = cfg.estimator.wrench_timeout_s
    assert not nf2.estimate(4.9 + timeout + 0.2).kinetic


def test_filter_bench_replays_the_recorded_stream(cfg):
    """sitl/filter_bench.py: the recorded stream holds every measurement, wrench and estimate
    call of the run; a replay gives one timing per estimate call, and a replayed filter ends
    where the recording one did (same inputs, same order)."""
    from sitl.filter_bench import compare, origin_of, process_model_variants, record_stream

    events = record_stream(cfg, "test1", "los-pid", seed=1, duration_s=3.0)
    kinds = {k for k, _ in events}
    assert kinds == {"push", "wrench", "est"}
    n_est = sum(1 for k, _ in events if k == "est")
    assert n_est == 30
    res = compare(process_model_variants(cfg), events, repeats=1)
    assert set(res) == {"kinematic", "kinetic"}
    assert all(r["periods"] == n_est and r["median_ms"] > 0.0 for r in res.values())
    nf = NavigationFilter(cfg, origin_of(cfg))
    last = None
    for kind, x in events:
        if kind == "push":
            nf.push(x)
        elif kind == "wrench":
            nf.push_wrench(x)
        else:
            last = nf.estimate(x)
    assert last.kinetic and last.state.t_s == pytest.approx(2.9)


@pytest.mark.slow
def test_gnss_bias_bound_is_a_consistent_kalman_filter():
    """scripts/gnss_bias_bound.py (docs/estimation.md: the navigation filter's position error
    against the best any filter can do with this receiver). Its Monte Carlo must agree with its
    own covariance (it knows the receiver's model exactly): the spread of the final errors over
    4000 runs equals √P within 5 % (the standard error of a sample σ is 1.1 %). Over a long run
    it settles at the steady state of the Riccati equation, and over Test 1's 200 s it lies
    between that and the receiver's own error."""
    import math

    import scipy.linalg as sl

    from scripts.gnss_bias_bound import rms_position_error_m

    kw = dict(sigma_w_m=1.0, sigma_b_m=1.5, tau_b_s=120.0, sigma_v_m_s=0.05, period_s=0.2)
    _, p_end, err_end = rms_position_error_m(duration_s=1000.0, runs=4000, **kw)
    assert np.std(err_end) == pytest.approx(math.sqrt(p_end), rel=0.05)
    phi = math.exp(-0.2 / 120.0)
    f = np.array([[1.0, 0.0], [0.0, phi]])
    q = np.diag([(0.05 * 0.2) ** 2, 1.5**2 * (1 - phi**2)])
    h = np.array([[1.0, 1.0]])
    prior = sl.solve_discrete_are(f.T, h.T, q, np.array([[1.0]]))
    post = prior - prior @ h.T @ h @ prior / (h @ prior @ h.T + 1.0)
    _, p_long, _ = rms_position_error_m(duration_s=10000.0, runs=10, **kw)
    assert math.sqrt(p_long) == pytest.approx(math.sqrt(post[0, 0]), rel=0.02)
    rms200, _, _ = rms_position_error_m(duration_s=200.0, runs=2000, **kw)
    per_axis = math.sqrt(np.mean(rms200**2))
    assert math.sqrt(post[0, 0]) < per_axis < math.hypot(1.0, 1.5)


@pytest.mark.slow
def test_gnss_bias_bound_for_a_perfect_hold():
    """The station-keeping bound of scripts/gnss_bias_bound.py (docs/guidance.md, LOITER): a
    perfect hold of the estimate moves, in truth, by e(t) − e(t₀). Over a hold of a few fixes
    that is the velocity integration alone (centimetres). With no wander and a perfect velocity
    the filter averages the white noise, so a hold begun at the first fix carries that fix's
    error e₀ ~ N(0, σ_w²) per axis and ends near e = 0: each run's p95 is ≈ |e₀|, whose median
    over runs is the Rayleigh median σ_w √(2 ln 2) = 1.177 σ_w. A hold begun at the first fixes
    moves further than one begun with the filter settled."""
    import math

    from scripts.gnss_bias_bound import hold_p95_m

    kw = dict(sigma_w_m=1.0, sigma_b_m=1.5, tau_b_s=120.0, sigma_v_m_s=0.05, period_s=0.2)
    short = hold_p95_m(filter_age_s=600.0, hold_s=1.0, runs=200, **kw)
    assert np.median(short) < 0.1
    white = hold_p95_m(sigma_w_m=2.0, sigma_b_m=0.0, tau_b_s=120.0, sigma_v_m_s=0.0,
                       period_s=0.2, filter_age_s=0.2, hold_s=600.0, runs=4000)
    assert np.median(white) == pytest.approx(2.0 * math.sqrt(2.0 * math.log(2.0)), rel=0.05)
    early = hold_p95_m(filter_age_s=0.4, hold_s=300.0, runs=1000, **kw)
    settled = hold_p95_m(filter_age_s=300.0, hold_s=300.0, runs=1000, **kw)
    assert np.median(early) > 1.1 * np.median(settled)
