"""Eq. 11 allocation: round trips, limits, priority outside the set, attainable sets.

Tolerances: round trips 1 N / 1 N·m (issue 2); limits are checked with no tolerance beyond
1e-9 of float rounding; optimality against brute force is held to the grid resolution stated at
each test. Every random test uses a fixed seed and prints it on failure.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize, minimize_scalar

from autopilot.allocation import LIMIT_NAMES, Allocator, ThrusterGeometry, thruster_wrench
from autopilot.attainable_set import (
    controller_limits,
    differential_polygon,
    min_side_force_N,
    rudder_boundary,
)
from autopilot.messages import ActuatorCommand


@pytest.fixture(scope="module")
def geom(cfg) -> ThrusterGeometry:
    return ThrusterGeometry.from_config(cfg.thrusters)


@pytest.fixture(scope="module")
def alloc(geom) -> Allocator:
    return Allocator(geom)


@pytest.fixture(scope="module")
def grid_wrench(geom):
    """Brute force: the wrench of every command on a 4-D grid of thrusts and rudder angles."""
    F, R, a = geom.max_forward_thrust_N, geom.max_reverse_thrust_N, geom.rudder_max_angle_rad
    ts = np.concatenate([np.linspace(-R, 0.0, 13), np.linspace(0.0, F, 17)[1:]])
    angs = np.linspace(-a, a, 29)
    tp, ts_, th, de = np.meshgrid(ts, ts, angs, angs, indexing="ij")
    tp, ts_, th, de = (x.ravel() for x in (tp, ts_, th, de))
    xp, xs = tp * np.cos(th), ts_ * np.cos(de)
    tv = tp * np.sin(th) + ts_ * np.sin(de)
    b, xt = geom.half_spacing_m, geom.x_position_m
    return xp + xs, tv, b * (xp - xs) + xt * tv


def _random_command(rng, geom) -> ActuatorCommand:
    F, R, a = geom.max_forward_thrust_N, geom.max_reverse_thrust_N, geom.rudder_max_angle_rad
    return ActuatorCommand(
        t_s=0.0,
        thrust_port_N=float(rng.uniform(-R, F)),
        thrust_stbd_N=float(rng.uniform(-R, F)),
        rudder_port_rad=float(rng.uniform(-a, a)),
        rudder_stbd_rad=float(rng.uniform(-a, a)),
    )


def _wrench(geom, c: ActuatorCommand):
    return thruster_wrench(
        geom, c.thrust_port_N, c.thrust_stbd_N, c.rudder_port_rad, c.rudder_stbd_rad
    )


# --------------------------------------------------------------------------- geometry
def test_thruster_wrench_matches_cross_product_of_positions(geom):
    rng = np.random.default_rng(11)
    b, xt = geom.half_spacing_m, geom.x_position_m
    for _ in range(200):
        tp, ts = rng.uniform(-5000, 6500, 2)
        th, de = rng.uniform(-0.6, 0.6, 2)
        fp = tp * np.array([math.cos(th), math.sin(th), 0.0])
        fs = ts * np.array([math.cos(de), math.sin(de), 0.0])
        n = np.cross([xt, -b, 0.0], fp)[2] + np.cross([xt, b, 0.0], fs)[2]
        tu, tv, tr = thruster_wrench(geom, tp, ts, th, de)
        assert tu == pytest.approx(fp[0] + fs[0], abs=1e-9)
        assert tv == pytest.approx(fp[1] + fs[1], abs=1e-9)
        assert tr == pytest.approx(n, abs=1e-8)


def test_geometry_from_config(cfg, geom):
    assert geom.spacing_m == 1.7 and geom.half_spacing_m == 0.85
    assert geom.x_position_m == -4.4
    assert geom.rudder_max_angle_rad == pytest.approx(math.radians(35.0), abs=1e-15)
    assert geom.rudder_max_rate_rad_s == pytest.approx(math.radians(20.0), abs=1e-15)
    with pytest.raises(AttributeError):
        geom.spacing_m = 2.0  # frozen


def test_geometry_rejects_bad_values(geom):
    kw = {
        f: getattr(geom, f)
        for f in (
            "spacing_m", "x_position_m", "max_forward_thrust_N", "max_reverse_thrust_N",
            "thrust_rate_limit_N_s", "rudder_max_angle_rad", "rudder_max_rate_rad_s",
        )
    }
    for name, bad in (
        ("spacing_m", -1.0), ("max_reverse_thrust_N", 0.0), ("rudder_max_angle_rad", 2.0),
        ("x_position_m", math.nan),
    ):
        with pytest.raises(ValueError, match=name):
            ThrusterGeometry(**{**kw, name: bad})


# --------------------------------------------------------------------------- round trips
def test_round_trip_inside_attainable_set(alloc, geom):
    """Any wrench some legal command makes is realised within 1 N / 1 N·m (no rate limits)."""
    seed = 20
    rng = np.random.default_rng(seed)
    for i in range(2000):
        tu, _, tr = _wrench(geom, _random_command(rng, geom))
        res = alloc.allocate(0.0, tu, tr, None, None)
        assert abs(res.tau_u_N - tu) <= 1.0, (seed, i, tu, tr, res)
        assert abs(res.tau_r_Nm - tr) <= 1.0, (seed, i, tu, tr, res)
        assert not res.saturated, (seed, i, tu, tr, res)
        assert (res.tau_u_N, res.tau_v_N, res.tau_r_Nm) == _wrench(geom, res.command)


def test_round_trip_with_prev_near_solution(alloc, geom):
    """With prev = the rate-free answer nudged a little, rates do not bind: same round trip."""
    seed = 21
    rng = np.random.default_rng(seed)
    for i in range(500):
        tu, _, tr = _wrench(geom, _random_command(rng, geom))
        c = alloc.allocate(0.0, tu, tr, None, None).command
        a = geom.rudder_max_angle_rad
        prev = ActuatorCommand(
            t_s=-0.1,
            thrust_port_N=float(np.clip(c.thrust_port_N + rng.uniform(-100, 100), -5000, 6500)),
            thrust_stbd_N=float(np.clip(c.thrust_stbd_N + rng.uniform(-100, 100), -5000, 6500)),
            rudder_port_rad=float(np.clip(c.rudder_port_rad + rng.uniform(-0.01, 0.01), -a, a)),
            rudder_stbd_rad=float(np.clip(c.rudder_stbd_rad + rng.uniform(-0.01, 0.01), -a, a)),
        )
        res = alloc.allocate(0.0, tu, tr, prev, 0.1)
        assert abs(res.tau_u_N - tu) <= 1.0 and abs(res.tau_r_Nm - tr) <= 1.0, (seed, i, res)


def test_pure_differential_gives_zero_side_force_exactly(alloc, geom):
    seed = 22
    rng = np.random.default_rng(seed)
    poly = differential_polygon(geom)
    for i in range(1000):
        w = rng.dirichlet(np.ones(4))  # a point inside the parallelogram
        tu, tr = (w @ poly) * 0.999
        res = alloc.allocate(0.0, float(tu), float(tr), None, None)
        assert res.tau_v_N == 0.0, (seed, i, res)
        assert res.command.rudder_port_rad == 0.0 and res.command.rudder_stbd_rad == 0.0
        assert abs(res.tau_u_N - tu) <= 1e-6 and abs(res.tau_r_Nm - tr) <= 1e-6
        assert min_side_force_N(alloc, float(tu), float(tr)) == 0.0
    # with centred rudders before, rates do not change that
    prev = ActuatorCommand(0.0, 3000.0, 3000.0, 0.0, 0.0)
    res = alloc.allocate(0.1, 6200.0, 500.0, prev, 0.1)
    assert res.tau_v_N == 0.0 and not res.saturated


def test_beyond_differential_uses_least_side_force(alloc, geom):
    """Independent check: SLSQP from many starts finds no smaller |τ_v| for the same (τ_u, τ_r)."""
    F, R, a = geom.max_forward_thrust_N, geom.max_reverse_thrust_N, geom.rudder_max_angle_rad
    rng = np.random.default_rng(23)
    for tu, tr in ((0.0, 15000.0), (3000.0, -20000.0), (11000.0, 20000.0)):
        res = alloc.allocate(0.0, tu, tr, None, None)
        assert abs(res.tau_r_Nm - tr) <= 1.0 and abs(res.tau_u_N - tu) <= 1.0
        assert res.tau_v_N != 0.0
        best = math.inf
        for _ in range(10):
            x0 = [rng.uniform(-R, F), rng.uniform(-R, F), rng.uniform(-a, a), rng.uniform(-a, a)]
            sol = minimize(
                lambda x: thruster_wrench(geom, *x)[1] ** 2 * 1e-6,
                x0,
                method="SLSQP",
                bounds=[(-R, F), (-R, F), (-a, a), (-a, a)],
                constraints=[
                    {"type": "eq", "fun": lambda x, tu=tu: (thruster_wrench(geom, *x)[0] - tu)},
                    {"type": "eq", "fun": lambda x, tr=tr: (thruster_wrench(geom, *x)[2] - tr)},
                ],
                options={"maxiter": 300, "ftol": 1e-12},
            )
            w = thruster_wrench(geom, *sol.x)
            if sol.success and abs(w[0] - tu) < 0.5 and abs(w[2] - tr) < 0.5:
                best = min(best, abs(w[1]))
        assert best < math.inf
        assert abs(res.tau_v_N) <= best + 1.0, (tu, tr, res.tau_v_N, best)
        assert min_side_force_N(alloc, tu, tr) == pytest.approx(abs(res.tau_v_N), abs=1e-6)
        # the side force opposes the turn: τ_r,rudder = x_t τ_v has the sign of the extra yaw
        assert math.copysign(1.0, geom.x_position_m * res.tau_v_N) == math.copysign(1.0, tr)


# --------------------------------------------------------------------------- limits
def test_never_violates_a_limit_on_10000_random_demands(alloc, geom):
    seed = 24
    rng = np.random.default_rng(seed)
    F, R, a = geom.max_forward_thrust_N, geom.max_reverse_thrust_N, geom.rudder_max_angle_rad
    rate, slew = geom.thrust_rate_limit_N_s, geom.rudder_max_rate_rad_s
    n_prev = 0
    for i in range(10_000):
        scale = rng.choice([1.0, 5.0, 100.0])  # inside, around and far outside the set
        tu = float(rng.uniform(-15000, 15000) * scale)
        tr = float(rng.uniform(-50000, 50000) * scale)
        prev = dt = None
        if rng.random() < 0.6:
            prev = _random_command(rng, geom)
            dt = float(rng.choice([0.01, 0.1, rng.uniform(0.001, 2.0)]))
            n_prev += 1
        res = alloc.allocate(float(i), tu, tr, prev, dt)
        c = res.command
        info = (seed, i, tu, tr, prev, dt, c)
        assert -R <= c.thrust_port_N <= F and -R <= c.thrust_stbd_N <= F, info
        assert abs(c.rudder_port_rad) <= a and abs(c.rudder_stbd_rad) <= a, info
        if prev is not None:
            assert abs(c.thrust_port_N - prev.thrust_port_N) <= rate * dt * (1 + 1e-12), info
            assert abs(c.thrust_stbd_N - prev.thrust_stbd_N) <= rate * dt * (1 + 1e-12), info
            assert abs(c.rudder_port_rad - prev.rudder_port_rad) <= slew * dt + 1e-12, info
            assert abs(c.rudder_stbd_rad - prev.rudder_stbd_rad) <= slew * dt + 1e-12, info
        assert (res.tau_u_N, res.tau_v_N, res.tau_r_Nm) == _wrench(geom, c), info
        assert res.active_limits <= LIMIT_NAMES, info
        assert res.saturated == bool({"yaw_saturated", "surge_saturated"} & res.active_limits)
        assert c.t_s == float(i)
    assert n_prev > 5000


def test_rate_and_slew_limits_are_reported(alloc, geom):
    prev = ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)
    res = alloc.allocate(0.1, 13000.0, 0.0, prev, 0.1)
    step = geom.thrust_rate_limit_N_s * 0.1
    assert res.command.thrust_port_N == pytest.approx(step, abs=1e-9)
    assert res.command.thrust_stbd_N == pytest.approx(step, abs=1e-9)
    assert {"thrust_port_rate", "thrust_stbd_rate", "surge_saturated"} <= res.active_limits
    assert "thrust_port_max" not in res.active_limits
    a = math.radians(30.0)
    prev = ActuatorCommand(0.0, 2000.0, 2000.0, a, a)
    res = alloc.allocate(0.1, 4000.0, 0.0, prev, 0.1)
    slew = geom.rudder_max_rate_rad_s * 0.1
    assert res.command.rudder_port_rad == pytest.approx(a - slew, abs=1e-12)
    assert {"rudder_port_rate", "rudder_stbd_rate"} <= res.active_limits
    # yaw first under rates too: with the rudders held at 28° this period, the thrusts (in
    # their ±400 N box) give the smallest |τ_r| any thrust pair in that box gives
    c = res.command
    tt = np.linspace(2000.0 - 400.0, 2000.0 + 400.0, 81)
    grid = [
        thruster_wrench(geom, p, s, c.rudder_port_rad, c.rudder_stbd_rad)[2] for p in tt for s in tt
    ]
    assert abs(res.tau_r_Nm) <= np.min(np.abs(grid)) + 1.0


def test_magnitude_and_angle_limits_are_reported(alloc):
    res = alloc.allocate(0.0, 0.0, 1e6, None, None)
    assert {"yaw_saturated", "rudder_port_angle", "rudder_stbd_angle"} <= res.active_limits
    res = alloc.allocate(0.0, -1e6, 0.0, None, None)
    assert {"thrust_port_min", "thrust_stbd_min", "surge_saturated"} <= res.active_limits
    assert res.tau_u_N == pytest.approx(-10000.0, abs=1e-9) and res.tau_v_N == 0.0
    res = alloc.allocate(0.0, 3000.0, 1000.0, None, None)
    assert res.active_limits == frozenset() and not res.saturated


# --------------------------------------------------------------------------- priority outside
def test_outside_the_set_yaw_first_then_surge(alloc, geom, grid_wrench):
    """Lexicographic optimality against a brute-force grid of commands.

    No grid command gets closer in yaw (tolerance 1 N·m); no grid command at least as close in
    yaw gets closer in surge (tolerance 1 N).
    """
    gu, _, gr = grid_wrench
    for tu, tr in (
        (0.0, 60000.0), (5000.0, 30000.0), (-9000.0, -25000.0), (13000.0, 20000.0),
        (20000.0, 0.0), (-30000.0, 5000.0), (12000.0, -30000.0), (2000.0, 36000.0),
    ):
        res = alloc.allocate(0.0, tu, tr, None, None)
        ey, eu = abs(res.tau_r_Nm - tr), abs(res.tau_u_N - tu)
        assert ey <= np.min(np.abs(gr - tr)) + 1.0, (tu, tr, res)
        as_good = np.abs(gr - tr) <= ey
        if np.any(as_good):
            assert eu <= np.min(np.abs(gu[as_good] - tu)) + 1.0, (tu, tr, res)
        assert res.saturated


def test_yaw_beyond_the_peak_gives_the_peak(alloc, grid_wrench):
    _, _, gr = grid_wrench
    res = alloc.allocate(0.0, 0.0, 1e9, None, None)
    assert res.tau_r_Nm >= gr.max() - 1e-6
    res_neg = alloc.allocate(0.0, 0.0, -1e9, None, None)
    assert res_neg.tau_r_Nm == pytest.approx(-res.tau_r_Nm, abs=1e-6)  # mirror symmetry
    assert res_neg.tau_v_N == pytest.approx(-res.tau_v_N, abs=1e-6)


# --------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"tau_u_N": math.nan}, "tau_u_N"),
        ({"tau_r_Nm": math.inf}, "tau_r_Nm"),
        ({"tau_r_Nm": -math.inf}, "tau_r_Nm"),
        ({"t_s": math.nan}, "t_s"),
        ({"tau_u_N": "100"}, "tau_u_N"),
        ({"prev": ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0), "dt_s": -0.1}, "dt_s"),
        ({"prev": ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0), "dt_s": 0.0}, "dt_s"),
        ({"prev": ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0), "dt_s": math.nan}, "dt_s"),
        ({"prev": ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)}, "dt_s"),
        ({"prev": ActuatorCommand(0.0, 7000.0, 0.0, 0.0, 0.0), "dt_s": 0.1}, "thrust_port_N"),
        ({"prev": ActuatorCommand(0.0, 0.0, 0.0, 0.0, 1.0), "dt_s": 0.1}, "rudder_stbd_rad"),
        ({"prev": ActuatorCommand(0.0, 0.0, math.nan, 0.0, 0.0), "dt_s": 0.1}, "thrust_stbd_N"),
        ({"prev": (0.0, 0.0, 0.0, 0.0), "dt_s": 0.1}, "prev"),
    ],
)
def test_bad_inputs_raise_naming_the_argument(alloc, kwargs, name):
    args = {"t_s": 0.0, "tau_u_N": 1000.0, "tau_r_Nm": 0.0, "prev": None, "dt_s": None}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name) as err:
        alloc.allocate(**args)
    assert "must" in str(err.value)  # says what is allowed


# --------------------------------------------------------------------------- attainable sets
def test_differential_polygon_vertices_are_attainable_with_zero_side_force(alloc, geom):
    poly = differential_polygon(geom)
    assert poly.tolist() == [[-10000.0, 0.0], [1500.0, -9775.0], [13000.0, 0.0], [1500.0, 9775.0]]
    for tu, tr in poly:
        res = alloc.allocate(0.0, tu, tr, None, None)
        assert abs(res.tau_u_N - tu) <= 1e-6 and abs(res.tau_r_Nm - tr) <= 1e-6
        assert res.tau_v_N == 0.0


def test_rudder_boundary_is_attainable_and_tight(alloc, geom, grid_wrench):
    bnd = rudder_boundary(alloc, n=231)
    for tu, tr, tv in zip(bnd.tau_u_N, bnd.tau_r_max_Nm, bnd.tau_v_N, strict=True):
        res = alloc.allocate(0.0, float(tu), float(tr), None, None)
        c = res.command
        w = thruster_wrench(
            geom, c.thrust_port_N, c.thrust_stbd_N, c.rudder_port_rad, c.rudder_stbd_rad
        )
        assert abs(w[0] - tu) <= 1.0 and abs(w[2] - tr) <= 1.0, (tu, tr, w)
        assert abs(w[1] - tv) <= 1.0  # the reported side-force cost is what it costs
    # tight: no command on the brute-force grid exceeds the exact max yaw (1 N·m)
    gu, _, gr = grid_wrench
    exact = np.array([alloc.max_yaw_Nm(float(u)) for u in gu[::53]])
    assert np.all(np.abs(gr[::53]) <= exact + 1.0)
    # and the boundary is reached: grid commands come within the grid resolution of it
    assert np.max(np.abs(gr)) >= 0.97 * np.max(bnd.tau_r_max_Nm)
    # published numbers (docs/allocation.md): peak 37.03 kN·m at τ_u = (F − R) cos 35°
    i = int(np.argmax(bnd.tau_r_max_Nm))
    assert alloc.max_yaw_Nm(0.0) == pytest.approx(32200.2, abs=1.0)
    assert bnd.tau_r_max_Nm[i] <= 37030.2
    assert alloc.max_yaw_Nm(1500.0 * math.cos(math.radians(35.0))) == pytest.approx(37030.2, 1)


@pytest.mark.parametrize("mode", ["rudder", "differential"])
def test_controller_limits_inside_table2_and_attainable(cfg, alloc, geom, mode):
    lim = controller_limits(cfg, mode, alloc)
    t2 = cfg.limits
    assert t2.tau_u_min_N <= lim.tau_u_min_N < lim.tau_u_max_N <= t2.tau_u_max_N
    assert 0.0 < lim.tau_r_max_Nm <= t2.tau_r_max_Nm
    box = [
        (u, r)
        for u in np.linspace(lim.tau_u_min_N, lim.tau_u_max_N, 41)
        for r in (lim.tau_r_max_Nm, -lim.tau_r_max_Nm)
    ]
    for u, r in box:  # box ⊂ polygon ⊂ attainable
        assert lim.contains(u, r), (u, r)
    for u, r in [*box, *lim.vertices]:
        res = alloc.allocate(0.0, float(u), float(r), None, None)
        assert abs(res.tau_u_N - u) <= 1.0 and abs(res.tau_r_Nm - r) <= 1.0, (mode, u, r)
        if mode == "differential":
            assert res.tau_v_N == 0.0
        assert t2.tau_u_min_N - 1e-6 <= u <= t2.tau_u_max_N + 1e-6
        assert abs(r) <= t2.tau_r_max_Nm + 1e-6
    # rows are unit normals and the vertices satisfy them
    assert np.allclose(np.linalg.norm(lim.A, axis=1), 1.0)
    assert np.all(lim.A @ lim.vertices.T <= lim.b[:, None] + 1e-6)
    assert not lim.contains(t2.tau_u_max_N + 1.0, 0.0)


def test_controller_limits_rejects_unknown_mode(cfg):
    with pytest.raises(ValueError, match="mode"):
        controller_limits(cfg, "both")


def test_deterministic(geom, alloc):
    other = Allocator(geom)
    prev = ActuatorCommand(0.0, 1000.0, -500.0, 0.1, -0.2)
    for args in ((0.0, 5000.0, 25000.0, None, None), (0.0, 2000.0, -8000.0, prev, 0.1)):
        assert alloc.allocate(*args) == other.allocate(*args) == alloc.allocate(*args)


def test_controller_box_over_a_required_surge_range(cfg, alloc):
    lim = controller_limits(cfg, "rudder", alloc, tau_u_range_N=(-2000.0, 12000.0))
    assert (lim.tau_u_min_N, lim.tau_u_max_N) == (-2000.0, 12000.0)
    # the yaw is the least max yaw over the range (the dip near τ_u = 5.3 kN), rounded down
    us = np.linspace(-2000.0, 12000.0, 141)
    j = int(np.argmin([alloc.max_yaw_Nm(float(u)) for u in us]))
    dense = minimize_scalar(
        lambda u: alloc.max_yaw_Nm(float(u)), bounds=(us[max(j - 1, 0)], us[min(j + 1, 140)]),
        method="bounded", options={"xatol": 1e-6},
    ).fun
    assert dense - 10.0 <= lim.tau_r_max_Nm <= dense
    for u in np.linspace(-2000.0, 12000.0, 57):
        assert lim.contains(float(u), lim.tau_r_max_Nm)
        assert alloc.max_yaw_Nm(float(u)) >= lim.tau_r_max_Nm
    for bad in ((5.0, 1.0), (-20000.0, 0.0), (math.nan, 1.0), "ab"):
        with pytest.raises(ValueError, match="tau_u_range_N"):
            controller_limits(cfg, "rudder", alloc, tau_u_range_N=bad)


@pytest.mark.parametrize(
    ("x_t", "fwd", "rev", "a_max_deg"),
    [(3.0, 6500.0, 5000.0, 35.0), (-4.4, 5000.0, 6000.0, 20.0), (0.0, 6500.0, 5000.0, 35.0),
     (-1.0, 3000.0, 1000.0, 60.0)],
)
def test_round_trip_for_other_geometries(x_t, fwd, rev, a_max_deg):
    """Nothing is tuned to the Explorer numbers: thrusters ahead of the CG, at it, stronger
    reverse than forward, wide rudders."""
    g = ThrusterGeometry(1.2, x_t, fwd, rev, 3000.0, math.radians(a_max_deg), math.radians(20))
    al = Allocator(g, table_points=301)
    rng = np.random.default_rng(25)
    for i in range(300):
        tu, _, tr = _wrench(g, _random_command(rng, g))
        res = al.allocate(0.0, tu, tr, None, None)
        assert abs(res.tau_u_N - tu) <= 1.0 and abs(res.tau_r_Nm - tr) <= 1.0, (x_t, i, res)
