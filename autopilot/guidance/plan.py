"""A plan: the path from where the reference (or the boat) is, through waypoints, to a stop,
sampled on an arc-length grid with its speed profile and reference heading.

Building one (:func:`build_plan`):

1. **Corners.** Each interior waypoint is rounded by a circular fillet of radius
   R = R_min(u) at the slower of its two legs' speeds (:class:`~autopilot.guidance.turning.
   TurnTable`). If the tangent length R tan(|Δχ|/2) does not fit on the legs (half a leg per
   rounded end), R shrinks to fit and the corner's speed drops to the fastest speed whose R_min
   is that small ("slowing for turns"). A turn sharper than ``pivot_turn_rad`` (the sequencer
   only counts a waypoint passed when the boat crosses the line through it perpendicular to
   the leg, which a fillet of a > 90° turn never does; both tests allow the same
   ``PASS_LINE_TOLERANCE_M``, so a right angle rounded on the wire is still a fillet), or one
   that does not fit even at the slowest speed, becomes a stop: the plan ends there and the
   next plan starts from it.
2. **Rejoin.** The plan starts exactly at the start pose (the reference's, so nothing jumps,
   or the boat's when it is far from the reference) with a Dubins CSC curve of radius R_min at
   the start speed onto the path. The join point s_j minimises L_Dubins(s_j) − λ (s_j − s_p),
   s_p the start's projection on the path: on the path it is a straight continuation, off it
   an approach at a moderate angle.
3. **Speed.** Caps: the leg's speed (cruise, DO_CHANGE_SPEED), on arcs the fastest speed for
   that radius, 0 at the stop. A backward pass with the planned deceleration d(u) and a forward
   pass from the start speed with the planned acceleration a(u) (and at most the emergency
   deceleration, so the start speed is never cut) give v(s). a(u), d(u) are shares of the
   surge force the controller's box leaves after the drag at u (docs/guidance.md).
4. **Heading.** ψ_d = χ − β with β the hull's steady-turn sideslip at (v(s), κ(s)), smoothed
   over ``sideslip_smoothing_s`` of travel and blended at the start to the start's own β.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from autopilot.control.base import InputLimits
from autopilot.gnc import sat, wrap_pi
from autopilot.guidance.config import GuidanceConfig
from autopilot.guidance.path import Path, Primitive, dubins_csc, fillet_polyline
from autopilot.guidance.turning import TurnTable
from autopilot.vessel import HullParams
from mission.sequencer import PASS_LINE_TOLERANCE_M


@dataclass(frozen=True, slots=True)
class PlanWaypoint:
    """One waypoint the plan goes through, in local NED."""

    seq: int  # mission item, or -1 (GUIDED/RTL/HOLD target)
    x_m: float  # north
    y_m: float  # east
    speed_m_s: float  # speed on the leg towards it
    stop: bool  # the reference stops here (hold time, loiter, RTL, last item)
    # The sequencer counts it reached within this distance (m; inf: no constraint) ...
    acceptance_radius_m: float = math.inf
    # ... or once the boat crosses the line through it perpendicular to its leg (a plain
    # waypoint whose leg has a known start; ArduPilot Rover's rule)
    passable: bool = True


@dataclass(frozen=True, slots=True)
class StartState:
    """Where a plan starts: a pose with its course and ground speed along the course."""

    x_m: float  # north
    y_m: float  # east
    psi_rad: float  # heading
    beta_rad: float  # sideslip: course χ = ψ + β
    speed_m_s: float  # ≥ 0, ground speed along the course


@dataclass(frozen=True)
class Plan:
    """A sampled plan (arrays on the arc-length grid ``s_m``)."""

    path: Path
    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    chi_rad: np.ndarray  # course, unwrapped
    kappa_per_m: np.ndarray
    speed_m_s: np.ndarray  # v(s), ≥ 0, 0 at the end
    beta_rad: np.ndarray  # sideslip of the reference vessel
    psi_rad: np.ndarray  # reference heading χ − β, unwrapped
    dpsi_ds_per_m: np.ndarray
    waypoints: tuple[PlanWaypoint, ...]  # the waypoints planned (the last is the stop)
    waypoint_s_m: tuple[float, ...]  # arc length of each (nearest path point), NaN if skipped
    join_s_m: float  # where the rejoin curve meets the waypoint path
    corner_radii_m: tuple[float, ...]  # fillet radius per interior waypoint (0: none)
    truncated: bool  # more waypoints follow that this plan does not include

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def speed_sq_at(self, s_m: np.ndarray | float) -> np.ndarray:
        return np.interp(s_m, self.s_m, self.speed_m_s**2)

    def nearest_s(self, x_m: float, y_m: float, lo_m: float, hi_m: float) -> tuple[float, float]:
        """(s, signed distance) of the grid point nearest (x, y) within [lo, hi]; the distance
        is positive when the point is to starboard of the path."""
        i0 = int(np.searchsorted(self.s_m, max(lo_m, 0.0)))
        i1 = int(np.searchsorted(self.s_m, min(hi_m, self.length_m), side="right"))
        i1 = max(i1, i0 + 1)
        dx = x_m - self.x_m[i0:i1]
        dy = y_m - self.y_m[i0:i1]
        d2 = dx * dx + dy * dy
        j = int(np.argmin(d2))
        c = self.chi_rad[i0 + j]
        lateral = -dx[j] * math.sin(c) + dy[j] * math.cos(c)
        return float(self.s_m[i0 + j]), float(math.copysign(math.sqrt(d2[j]), lateral))


def accel_limits(
    hull: HullParams, limits: InputLimits, cfg: GuidanceConfig, u_m_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Planned acceleration a(u) and deceleration d(u) (m/s², both > 0) at speed u.

    a(u) = f_a (τ_u,max − X(u)) / m11,  d(u) = f_d (|τ_u,min| + X(u)) / m11,
    X(u) = X_u u + X_|u|u u², the straight-line drag (it helps braking).
    """
    u = np.abs(np.asarray(u_m_s, dtype=float))
    drag = hull.x_u_kg_s * u + hull.x_uu_kg_m * u * u
    sp = cfg.speed
    a = sp.accel_force_fraction * np.maximum(limits.tau_u_max_N - drag, 0.0) / hull.m11
    d = sp.decel_force_fraction * (abs(min(limits.tau_u_min_N, 0.0)) + drag) / hull.m11
    return np.maximum(a, 1e-3), np.maximum(d, 1e-3)


def _cut_primitive(p: Primitive, sigma: float) -> Primitive:
    x, y, c, _k = p.at(np.array([sigma]))
    return Primitive(float(x[0]), float(y[0]), float(c[0]), p.kappa_per_m, p.length_m - sigma)


def _shift_course(p: Primitive, dchi: float) -> Primitive:
    return Primitive(p.x0_m, p.y0_m, p.chi0_rad + dchi, p.kappa_per_m, p.length_m)


def plan_corners(
    points: list[tuple[float, float]],
    speeds: list[float],
    table: TurnTable,
    pivot_turn_rad: float,
    reach_m_s: list[float] | None = None,
    acceptance: list[tuple[float, bool]] | None = None,
    acceptance_share: float = 0.6,
    passed_rule_max_turn_rad: float = math.radians(80.0),
    max_offset_m: float | None = None,
) -> tuple[list[float], list[float], int | None]:
    """Fillet radius and speed per interior vertex, and the first vertex that must be a stop.

    Parameters
    ----------
    points : polyline vertices (start, waypoints...).
    speeds : speed of each leg (len(points) − 1).
    table : the turn table.
    reach_m_s : per interior vertex, the speed the reference may still have there when it
        starts faster than the legs' speeds (the corner is sized for it); ``None``: none.
    pivot_turn_rad : turns sharper than this stop at the vertex.
    acceptance : per interior vertex, (acceptance radius m, passable) of its waypoint: a
        vertex the boat cannot count as passed by crossing its perpendicular line (not
        passable, or a turn sharper than ``passed_rule_max_turn_rad``, where the next leg runs
        along that line) gets a fillet that passes it within ``acceptance_share`` of the
        radius: R ≤ share · a / (sec(Δχ/2) − 1) — so the sequencer sees every waypoint reached.
    max_offset_m : the largest distance the fillet may pass from the legs (the path's cut of
        the corner), ``None``: no limit. A fillet of radius R tangent to both legs of a turn
        Δχ is furthest from them at its midpoint, R (1 − cos(Δχ/2)) — so R ≤ c / (1 −
        cos(Δχ/2)), and the corner speed drops to what that radius allows; a corner that needs
        less than the smallest radius becomes a stop.

    Returns
    -------
    (radii, corner_speeds, stop_index): one entry per interior vertex up to (excluding) the
    stop; ``stop_index`` is the vertex index where the path must end early, or ``None``.
    """
    n = len(points)
    legs = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(points)]
    courses = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in itertools.pairwise(points)]
    floor = float(table.min_radius_table_m[0])
    radii: list[float] = []
    cspeeds: list[float] = []
    for i in range(1, n - 1):
        turn = wrap_pi(courses[i] - courses[i - 1])
        u_leg = min(speeds[i - 1], speeds[i])
        if reach_m_s is not None:
            u_leg = max(u_leg, reach_m_s[i - 1])
        if abs(turn) < math.radians(0.1):
            radii.append(0.0)
            cspeeds.append(u_leg)
            continue
        tan_half = math.tan(0.5 * abs(turn))
        # half of a leg for each rounded end; the whole first leg (its start is not rounded)
        # and the whole last leg (it ends at the stop)
        share_in = legs[i - 1] * (1.0 if i == 1 else 0.5)
        share_out = legs[i] * (1.0 if i == n - 2 else 0.5)
        avail = 0.95 * min(share_in, share_out)
        want = table.min_radius_m(u_leg)
        r = min(want, avail / tan_half)
        if abs(turn) > pivot_turn_rad + PASS_LINE_TOLERANCE_M / max(r, floor):
            # Sharper than the pivot turn by more than the sequencer's tolerance allows: a
            # fillet of a turn 90° + δ stays about r·δ short of the waypoint's perpendicular
            # line, so a right angle whose waypoints came through the wire's 1e-7° rounding
            # (δ of a few 1e-5 rad) is still filleted, and only a really sharper turn stops.
            return radii, cspeeds, i
        if acceptance is not None:
            acc, passable = acceptance[i - 1]
            if math.isfinite(acc) and not (passable and abs(turn) <= passed_rule_max_turn_rad):
                r = min(r, acceptance_share * acc / (1.0 / math.cos(0.5 * abs(turn)) - 1.0))
        if max_offset_m is not None:
            r = min(r, max_offset_m / (1.0 - math.cos(0.5 * abs(turn))))
        if r < floor - 1e-9:
            return radii, cspeeds, i
        radii.append(r)
        cspeeds.append(min(u_leg, table.max_speed_for_radius_m_s(r)))
    return radii, cspeeds, None


def build_plan(
    start: StartState,
    leg_origin: tuple[float, float] | None,
    waypoints: list[PlanWaypoint],
    table: TurnTable,
    hull: HullParams,
    limits: InputLimits,
    cfg: GuidanceConfig,
    pivot_turn_rad: float = math.radians(90.0),
    *,
    direct_join: bool = False,
) -> Plan:
    """Plan from ``start`` through ``waypoints`` to the first stop (see the module docstring).

    Parameters
    ----------
    start : the pose, course and speed the plan starts with.
    leg_origin : start of the first leg (the previous waypoint), ``None``: the start position.
    waypoints : in order; the last one is treated as a stop whatever its flag.
    table, hull, limits, cfg : the turn table, hull, controller box and guidance parameters.
    pivot_turn_rad : sharper turns stop at the waypoint.
    direct_join : a start within ``rejoin.direct_join_distance_m`` of the path and
        ``direct_join_heading_deg`` of its course starts on the path at its projection (no
        rejoin curve). Only for a plan from the boat: from the reference it would be a jump.
    """
    if not waypoints:
        raise ValueError("a plan needs at least one waypoint")
    sp = cfg.speed
    # the polyline: leg origin, then waypoints up to the first stop; merge points < 1 m apart
    origin = leg_origin if leg_origin is not None else (start.x_m, start.y_m)
    pts: list[tuple[float, float]] = [origin]
    wps: list[PlanWaypoint] = []
    truncated = False
    for k, w in enumerate(waypoints):
        if math.hypot(w.x_m - pts[-1][0], w.y_m - pts[-1][1]) < 1.0:
            if wps:
                wps[-1] = w if w.stop else wps[-1]
            elif math.hypot(w.x_m - start.x_m, w.y_m - start.y_m) >= 1.0 or leg_origin is None:
                # the first waypoint sits on the leg origin: keep it as a point of its own
                pts.append((w.x_m + 0.0, w.y_m + 1e-3))
                wps.append(w)
            continue
        pts.append((w.x_m, w.y_m))
        wps.append(w)
        if w.stop:
            truncated = k < len(waypoints) - 1
            break
    if not wps:
        wps = [waypoints[0]]
        pts.append((waypoints[0].x_m, waypoints[0].y_m + 1e-3))
    speeds = [sat(w.speed_m_s, sp.min_speed_m_s, sp.max_speed_m_s) for w in wps]
    # a start faster than the legs slows at the least planned deceleration: size the corners
    # for the speed it may still have there
    u_start = max(0.0, start.speed_m_s)
    _a0, d_least = accel_limits(hull, limits, cfg, np.array([0.0]))
    dist = math.hypot(pts[1][0] - start.x_m, pts[1][1] - start.y_m)
    reach = []
    for i in range(1, len(pts) - 1):
        reach.append(math.sqrt(max(u_start**2 - 2.0 * float(d_least[0]) * dist, 0.0)))
        dist += math.hypot(pts[i + 1][0] - pts[i][0], pts[i + 1][1] - pts[i][1])
    acc = [(w.acceptance_radius_m, w.passable) for w in wps[:-1]]
    radii, cspeeds, stop_at = plan_corners(
        pts, speeds, table, pivot_turn_rad, reach, acc, cfg.path.corner_acceptance_share,
        math.radians(cfg.path.passed_rule_max_turn_deg), cfg.path.max_corner_offset_m)
    if stop_at is not None:
        truncated = True
        pts = pts[: stop_at + 1]
        wps = wps[:stop_at]
        speeds = speeds[:stop_at]
    if wps[-1].stop is False:
        wps[-1] = replace(wps[-1], stop=True)
    radii = radii[: len(pts) - 2]
    cspeeds = cspeeds[: len(pts) - 2]
    prims, vertex_s = fillet_polyline(pts, radii)
    base = Path(prims)

    # --- rejoin from the start pose with a Dubins curve
    u0 = u_start
    # at the start speed, but not faster than the first leg's: a start faster than the leg
    # (a boat thrown off at speed) is slowed on the curve at up to the emergency deceleration
    # (the speed profile below) instead of being sent round a loop of R_min(start speed) —
    # with the join point held before the first waypoint, that loop can be a kilometre long
    # (measured: a boat at 4.1 m/s, R_min 124 m, a 1278 m curve onto a 100 m leg)
    rho = table.min_radius_m(sat(u0, sp.min_speed_m_s, speeds[0]))  # speeds[] ≥ the minimum
    chi0 = start.psi_rad + start.beta_rad
    s_target = vertex_s[1]
    s_p, _d = _nearest(base, start.x_m, start.y_m, 0.0, s_target)
    px_, py_, pchi_, _pk = base.evaluate(np.array([s_p]))
    dist = math.hypot(start.x_m - float(px_[0]), start.y_m - float(py_[0]))
    rj = cfg.rejoin
    d_min = rj.min_join_distance_m
    d_max = max(8.0 * rho, 3.0 * dist + 4.0 * rho, 50.0)
    # The join point is never past the first waypoint (the sequencer's current target): at
    # most its point on the waypoint path (the fillet's midpoint, or the waypoint itself), so
    # the plan passes it as closely as the waypoint path does. A join further on cuts across
    # the water and skips that waypoint and the ones after it; the sequencer then counts them
    # by their passed lines wherever the boat crosses those, far from the waypoints.
    s_first = float(vertex_s[1])
    if direct_join and dist <= rj.direct_join_distance_m \
            and abs(float(wrap_pi(chi0 - float(pchi_[0])))) <= rj.direct_join_heading_rad:
        # close to the path and along it: start on it (the controller takes the offset out)
        s_j, dub, dub_len = min(s_p, s_first), [], 0.0
    else:
        lo = min(s_p + d_min, s_first)
        hi = min(base.length_m, s_p + d_max, s_first)
        if lo >= base.length_m:
            cands = np.array([base.length_m])
        else:
            cands = np.linspace(lo, max(hi, lo), max(2, min(120, int((hi - lo) / 1.0) + 1)))
        cx, cy, cc, _ck = base.evaluate(cands)
        best = None
        for sj, gx, gy, gc in zip(cands, cx, cy, cc, strict=True):
            res = dubins_csc((start.x_m, start.y_m, chi0), (float(gx), float(gy), float(gc)),
                             rho)
            if res is None:
                continue
            cost = res[1] - rj.along_track_weight * (sj - s_p)
            if best is None or cost < best[0]:
                best = (cost, float(sj), res[0], res[1])
        if best is None:  # cannot happen for CSC words with the same-side pair; keep it explicit
            raise ValueError("no Dubins curve joins the start pose to the path")
        _cost, s_j, dub, dub_len = best
    # the path from s_j on, its course shifted by whole turns to continue the Dubins end course
    tail: list[Primitive] = []
    for i, p in enumerate(base.primitives):
        a, b = base.starts_m[i], base.starts_m[i + 1]
        if b <= s_j + 1e-9:
            continue
        tail.append(_cut_primitive(p, s_j - a) if a < s_j else p)
    dub_end_chi = dub[-1].end()[2] if dub else chi0
    if tail:
        k = round((dub_end_chi - tail[0].chi0_rad) / (2 * math.pi))
        tail = [_shift_course(p, 2 * math.pi * k) for p in tail]
    path = Path([*dub, *tail]) if (dub_len > 1e-9 or tail) else base

    # --- sample
    ds = cfg.path.grid_step_m
    n = max(2, math.ceil(path.length_m / ds) + 1)
    s = np.linspace(0.0, path.length_m, n)
    x, y, chi, kap = path.evaluate(s)
    shift = dub_len - s_j
    wp_s = tuple(
        float(vs + shift) if vs + shift >= -1e-6 else math.nan for vs in vertex_s[1:]
    )

    # --- speed caps
    cap = np.empty(n)
    bounds = [0.0, *[v if math.isfinite(v) else 0.0 for v in wp_s]]
    for i, w_speed in enumerate(speeds):
        m = (s >= bounds[i] - 1e-9) & (s <= bounds[i + 1] + 1e-9)
        cap[m] = w_speed
    cap[s > bounds[-1]] = speeds[-1]
    # a start faster than the caps ahead (a lower DO_CHANGE_SPEED, a tight rejoin) slows down
    # at the least planned deceleration, not at once; arcs still cap it below
    u0 = max(0.0, start.speed_m_s)
    cap = np.maximum(cap, np.sqrt(np.maximum(u0 * u0 - 2.0 * float(d_least[0]) * s, 0.0)))
    curved = np.abs(kap) > 1e-9
    if np.any(curved):
        radius = 1.0 / np.abs(kap[curved])
        # fastest speed whose R_min ≤ the radius (the table is non-decreasing in u)
        idx = np.searchsorted(table.min_radius_table_m, radius + 1e-9, side="right") - 1
        ok_u = np.where(idx >= 0, table.speeds_m_s[np.clip(idx, 0, None)], sp.min_speed_m_s)
        cap[curved] = np.minimum(cap[curved], ok_u)
    cap = np.clip(cap, sp.min_speed_m_s, sp.max_speed_m_s)
    cap[-1] = 0.0
    v = _speed_profile(s, cap, u0, hull, limits, cfg)

    # --- heading with the sideslip of the steady turn
    beta = np.zeros(n)
    if cfg.turning.sideslip_feedforward:
        vss = table.sideslip_m_s(np.maximum(v, 1e-3), kap)
        beta = np.where(v > 0.3, np.arctan2(vss, np.maximum(v, 1e-3)), 0.0)
        w = max(1, round(max(float(np.max(v)), 0.5) * cfg.turning.sideslip_smoothing_s / ds))
        if w > 1:
            ker = np.ones(w) / w
            pad = np.concatenate([np.full(w, beta[0]), beta, np.full(w, beta[-1])])
            beta = np.convolve(pad, ker, mode="same")[w:-w]
        beta = np.where(v > 0.3, beta, beta * np.clip(v / 0.3, 0.0, 1.0))
    blend_len = max(5.0, 2.0 * rho)
    beta = beta + (start.beta_rad - beta[0]) * np.clip(1.0 - s / blend_len, 0.0, 1.0)
    psi = chi - beta
    dpsi = np.gradient(psi, s) if n > 2 else np.zeros(n)

    return Plan(
        path=path, s_m=s, x_m=x, y_m=y, chi_rad=chi, kappa_per_m=kap, speed_m_s=v,
        beta_rad=beta, psi_rad=psi, dpsi_ds_per_m=dpsi, waypoints=tuple(wps),
        waypoint_s_m=wp_s, join_s_m=float(dub_len), corner_radii_m=tuple(radii),
        truncated=truncated,
    )


def _nearest(path: Path, x: float, y: float, lo: float, hi: float) -> tuple[float, float]:
    s = np.linspace(lo, max(hi, lo + 1e-6), max(2, int((hi - lo) / 0.5) + 2))
    px, py, _c, _k = path.evaluate(s)
    d2 = (px - x) ** 2 + (py - y) ** 2
    j = int(np.argmin(d2))
    return float(s[j]), float(math.sqrt(d2[j]))


def _speed_profile(
    s: np.ndarray, cap: np.ndarray, u0: float, hull: HullParams, limits: InputLimits,
    cfg: GuidanceConfig,
) -> np.ndarray:
    n = s.size
    ds = np.diff(s).tolist()
    sp = cfg.speed
    xu, xuu, m11 = hull.x_u_kg_s, hull.x_uu_kg_m, hull.m11
    umax, umin = limits.tau_u_max_N, abs(min(limits.tau_u_min_N, 0.0))
    fa, fd = sp.accel_force_fraction, sp.decel_force_fraction
    b = cap.tolist()
    d_comf = 1e-3
    for i in range(n - 2, -1, -1):
        u = b[i + 1]
        d = max(fd * (umin + xu * u + xuu * u * u) / m11, 1e-3)
        d_comf = max(d_comf, d)
        b[i] = min(b[i], math.sqrt(u * u + 2.0 * d * ds[i]))
    f = [0.0] * n
    f[0] = u0
    # A start faster than the planned profile allows (a stop closer than the planned
    # deceleration needs, a boat thrown off at speed) brakes uniformly at the least deceleration
    # that meets every cap, at most the emergency one — not at the emergency deceleration first
    # and the planned one after: the boat cannot follow a reference that brakes harder than its
    # reverse thrust allows (measured: LOITER entered at 1.5 m/s, the boat 25 m past a
    # reference that stopped 4 m ahead at 0.6 m/s²).
    s_rel = np.asarray(s[1:]) - float(s[0])
    hard = np.asarray(cap[1:], dtype=float)  # the caps themselves (stops, arcs), not b
    short = (hard < u0) & (s_rel > 1e-9)
    d_req = (float(np.max((u0 * u0 - hard[short] ** 2) / (2.0 * s_rel[short])))
             if short.any() else 0.0)
    de = min(sp.emergency_decel_m_s2, max(d_req, d_comf))
    for i in range(1, n):
        u = f[i - 1]
        a = max(fa * max(umax - xu * u - xuu * u * u, 0.0) / m11, 1e-3)
        hi = math.sqrt(u * u + 2.0 * a * ds[i - 1])
        lo = math.sqrt(max(u * u - 2.0 * de * ds[i - 1], 0.0))
        f[i] = sat(b[i], lo, hi)
    return np.asarray(f)
