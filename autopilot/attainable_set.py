"""Offline tools beside the allocation: the attainable (τ_u, τ_r) sets and the limit design.

Not boat code. The boat's control tick (``autopilot/autopilot.py``) needs only the geometry and
the online :class:`~autopilot.allocation.Allocator`; what is here answers design questions
about the same geometry:

* :func:`differential_polygon`, :func:`rudder_boundary`, :func:`min_side_force_N` — the
  attainable set with and without rudders and the side force a demand costs (the analysis of
  docs/allocation.md §2, plotted by ``scripts/plot_attainable_set.py``);
* :func:`controller_limits` — the offline design of a controller's input limits as Table 2 ∩
  the attainable set (an LP, ≈ 0.25 s; the scenarios call it once at set-up).

They read the allocator's exact per-τ_u solves (its private helpers), so they stay in step with
what the allocator really does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.allocation import Allocator, ThrusterGeometry, _finite
from autopilot.config import ExplorerConfig


# --------------------------------------------------------------------------- attainable sets
def differential_polygon(geom: ThrusterGeometry) -> np.ndarray:
    """Attainable (τ_u, τ_r) with τ_v = 0 (differential thrust): a parallelogram, CCW.

    With τ_v = 0 the rudders cannot add yaw and only shorten X_i, so rudders centred lose
    nothing: τ_u = T_p + T_s, τ_r = b (T_p − T_s), T_i ∈ [−R, F]. Rows are [τ_u_N, τ_r_Nm].
    """
    F, R, b = geom.max_forward_thrust_N, geom.max_reverse_thrust_N, geom.half_spacing_m
    return np.array(
        [[-2.0 * R, 0.0], [F - R, -b * (F + R)], [2.0 * F, 0.0], [F - R, b * (F + R)]]
    )


@dataclass(frozen=True)
class AttainableBoundary:
    """Upper edge of the attainable (τ_u, τ_r) set with rudders; the lower edge is its mirror."""

    tau_u_N: np.ndarray  # samples of τ_u over [−2R, 2F]
    tau_r_max_Nm: np.ndarray  # largest τ_r at each τ_u (the set is symmetric: −τ_r likewise)
    tau_v_N: np.ndarray  # side force at that largest yaw (mirror point: −tau_v_N)

    def polygon(self) -> np.ndarray:
        """Closed boundary as (2n, 2) rows [τ_u, τ_r], upper edge then lower edge reversed."""
        up = np.column_stack([self.tau_u_N, self.tau_r_max_Nm])
        lo = np.column_stack([self.tau_u_N[::-1], -self.tau_r_max_Nm[::-1]])
        return np.vstack([up, lo])


def rudder_boundary(alloc: Allocator, n: int = 461) -> AttainableBoundary:
    """Sample the attainable set with rudders (τ_v free) at ``n`` τ_u values."""
    if not isinstance(n, int) or n < 2:
        raise ValueError(f"n = {n!r}: must be an integer >= 2")
    us = np.linspace(alloc.tau_u_min_N, alloc.tau_u_max_N, n)
    rs, vs = np.empty(n), np.empty(n)
    for i, u in enumerate(us):
        xp, xs, tv = alloc._solve_max(float(u))
        rs[i] = alloc._b * (xp - xs) + alloc._xt * tv
        vs[i] = tv
    return AttainableBoundary(tau_u_N=us, tau_r_max_Nm=rs, tau_v_N=vs)


def min_side_force_N(alloc: Allocator, tau_u_N: float, tau_r_Nm: float) -> float:
    """Least |τ_v| at which (τ_u, τ_r) is attainable; +inf if it is not attainable."""
    u, r = _finite("tau_u_N", tau_u_N), _finite("tau_r_Nm", tau_r_Nm)
    if u < alloc.tau_u_min_N or u > alloc.tau_u_max_N:
        return math.inf
    sol = alloc._solve_at(u, abs(r))
    return math.inf if sol is None else abs(sol[2])


# --------------------------------------------------------------------------- controller limits
@dataclass(frozen=True)
class ControllerLimits:
    """Limits on U = [τ_u, τ_r] for a controller: Table 2 ∩ what the thrusters can give.

    ``A @ [τ_u, τ_r] <= b`` is a convex polygon inside that intersection (rows normalised to
    unit length, so b is a distance in the mixed N / N·m plane); the box
    [tau_u_min_N, tau_u_max_N] × [−tau_r_max_Nm, tau_r_max_Nm] lies inside the polygon.
    """

    mode: str  # "rudder" (τ_v free, the default) or "differential" (τ_v = 0)
    tau_u_min_N: float
    tau_u_max_N: float
    tau_r_max_Nm: float
    A: np.ndarray  # (m, 2)
    b: np.ndarray  # (m,)
    vertices: np.ndarray  # (k, 2) polygon vertices [τ_u, τ_r], CCW

    def contains(self, tau_u_N: float, tau_r_Nm: float, tol: float = 1e-6) -> bool:
        """True if (τ_u, τ_r) satisfies every polygon row within ``tol``."""
        x = np.array([tau_u_N, tau_r_Nm])
        return bool(np.all(self.A @ x <= self.b + tol))


def _rows_from_upper(us: np.ndarray, cs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half-plane rows of the symmetric polygon |τ_r| <= c(τ_u), c concave piecewise linear."""
    # drop collinear vertices
    keep = [0]
    for i in range(1, len(us) - 1):
        s1 = (cs[i] - cs[keep[-1]]) / (us[i] - us[keep[-1]])
        s2 = (cs[i + 1] - cs[i]) / (us[i + 1] - us[i])
        if abs(s1 - s2) > 1e-9 * max(1.0, abs(s1)):
            keep.append(i)
    keep.append(len(us) - 1)
    us, cs = us[keep], cs[keep]
    rows, rhs = [], []
    for i in range(len(us) - 1):
        s = (cs[i + 1] - cs[i]) / (us[i + 1] - us[i])
        for sign in (1.0, -1.0):  # sign·τ_r <= c_i + s (τ_u − u_i)
            a = np.array([-s, sign])
            rows.append(a)
            rhs.append(cs[i] - s * us[i])
    rows.append(np.array([-1.0, 0.0]))
    rhs.append(-us[0])
    rows.append(np.array([1.0, 0.0]))
    rhs.append(us[-1])
    A, b = np.array(rows), np.array(rhs)
    nrm = np.linalg.norm(A, axis=1)
    verts = np.vstack([np.column_stack([us, -cs]), np.column_stack([us[::-1], cs[::-1]])])
    # remove duplicated end vertices where c = 0
    _, idx = np.unique(np.round(verts, 6), axis=0, return_index=True)
    verts = verts[np.sort(idx)]
    return A / nrm[:, None], b / nrm, verts


def _sample_cap(
    alloc: Allocator | None, geom: ThrusterGeometry, u_lo: float, u_hi: float, r_cap: float,
    mode: str, step_N: float = 10.0,
) -> tuple[np.ndarray, np.ndarray]:
    """min(max yaw, Table 2) on a ``step_N`` grid plus the exact local minima of the max yaw.

    Between two samples with no local minimum in between, the curve stays above the lower of
    the two, so a box or polygon that clears every sample clears the curve.
    """
    from scipy.optimize import minimize_scalar

    us = np.linspace(u_lo, u_hi, max(2, round((u_hi - u_lo) / step_N) + 1))
    F, R, bb = geom.max_forward_thrust_N, geom.max_reverse_thrust_N, geom.half_spacing_m

    def rmax(u: float) -> float:
        if mode == "differential":
            return bb * min(u + 2.0 * R, 2.0 * F - u)
        return alloc._max_at(u)[0]

    rs = np.array([rmax(float(u)) for u in us])
    extra_u, extra_r = [], []
    for i in range(1, len(us) - 1):
        if rs[i] <= rs[i - 1] and rs[i] <= rs[i + 1]:
            res = minimize_scalar(
                lambda x: rmax(float(x)), bounds=(us[i - 1], us[i + 1]), method="bounded",
                options={"xatol": 1e-6},
            )
            extra_u.append(float(res.x))
            extra_r.append(min(float(res.fun), float(rs[i])))
    pu = np.concatenate([us, extra_u])
    pr = np.concatenate([rs, extra_r])
    order = np.argsort(pu, kind="stable")
    return pu[order], np.clip(pr[order], 0.0, r_cap)


def _largest_box(pu: np.ndarray, pr: np.ndarray, levels: int = 2000) -> tuple[float, float, float]:
    """Largest-area box [u1, u2] × [−r, r] with every sample in [u1, u2] at or above r."""
    best = (0.0, float(pu[0]), float(pu[-1]))
    for r in np.linspace(0.0, float(pr.max()), levels + 1)[1:]:
        ok = np.concatenate([[False], pr >= r, [False]])
        d = np.diff(ok.astype(np.int8))
        starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
        widths = pu[ends] - pu[starts]
        j = int(np.argmax(widths))
        if r * widths[j] > best[0] * (best[2] - best[1]):
            best = (float(r), float(pu[starts[j]]), float(pu[ends[j]]))
    return best


def controller_limits(
    cfg: ExplorerConfig,
    mode: str = "rudder",
    alloc: Allocator | None = None,
    tau_u_range_N: tuple[float, float] | None = None,
) -> ControllerLimits:
    """The limits a controller on U = [τ_u, τ_r] should use: Table 2 ∩ attainable set.

    Parameters
    ----------
    cfg
        The loaded configuration (``thrusters:`` and ``limits:`` are used).
    mode
        ``"rudder"`` (default): the attainable set with rudders (τ_v free; the allocation then
        applies the least side force, see :func:`min_side_force_N`). ``"differential"``: τ_v = 0,
        the parallelogram of :func:`differential_polygon`.
    alloc
        An :class:`Allocator` of the same geometry, to reuse its table (optional).
    tau_u_range_N
        Optional (low, high) surge range the box must span; the box then has the largest yaw
        available over that whole range instead of the largest area.

    Returns
    -------
    ControllerLimits
        The box is the largest-area axis-aligned box inside Table 2 ∩ the attainable set,
        rounded inwards to 10 N / 10 N·m. The polygon is the largest-area convex polygon,
        symmetric in τ_r, with vertices on a 500 N τ_u grid, that lies inside the same
        intersection and contains the box (the rudder set is not convex; see the docs).
    """
    if mode not in ("rudder", "differential"):
        raise ValueError(f"mode = {mode!r}: must be 'rudder' or 'differential'")
    geom = ThrusterGeometry.from_config(cfg.thrusters)
    lim = cfg.limits
    if mode == "rudder" and alloc is None:
        alloc = Allocator(geom)
    u_lo = max(lim.tau_u_min_N, -2.0 * geom.max_reverse_thrust_N)
    u_hi = min(lim.tau_u_max_N, 2.0 * geom.max_forward_thrust_N)
    pu, pr = _sample_cap(alloc, geom, u_lo, u_hi, lim.tau_r_max_Nm, mode)
    if tau_u_range_N is None:
        r, b1, b2 = _largest_box(pu, pr)
    else:
        try:
            b1, b2 = (_finite("tau_u_range_N", float(x)) for x in tau_u_range_N)
        except (TypeError, ValueError):
            raise ValueError(
                f"tau_u_range_N = {tau_u_range_N!r}: must be two finite numbers (low, high)"
            ) from None
        if not u_lo <= b1 < b2 <= u_hi:
            raise ValueError(
                f"tau_u_range_N = {tau_u_range_N!r}: must satisfy {u_lo:.0f} <= low < high <= "
                f"{u_hi:.0f} N (Table 2 ∩ thrusters)"
            )
        inside = (pu >= b1) & (pu <= b2)
        ends = [float(alloc._max_at(x)[0]) if mode == "rudder" else float(
            np.interp(x, pu, pr)) for x in (b1, b2)]
        r = min(float(pr[inside].min()) if inside.any() else math.inf, *ends, lim.tau_r_max_Nm)
    r = math.floor(r / 10.0) * 10.0
    if tau_u_range_N is None:
        b1 = math.ceil(b1 / 10.0) * 10.0
        b2 = math.floor(b2 / 10.0) * 10.0
    us, cs = _concave_inner(pu, pr, u_lo, u_hi, lim.tau_r_max_Nm, (r, b1, b2))
    A, b, verts = _rows_from_upper(us, cs)
    return ControllerLimits(
        mode=mode, tau_u_min_N=b1, tau_u_max_N=b2, tau_r_max_Nm=r, A=A, b=b, vertices=verts
    )


def _concave_inner(
    pu: np.ndarray, pr: np.ndarray, u_lo: float, u_hi: float, r_cap: float,
    box: tuple[float, float, float], step_N: float = 500.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Largest-area concave piecewise-linear c(τ_u) under the samples and over the box (LP).

    Vertices every ``step_N`` plus the box edges; c <= sample at every sample point,
    c >= box height at the box edges (so, being concave, over the whole box), 0 <= c <= r_cap.
    """
    from scipy.optimize import linprog

    r_box, b1, b2 = box
    n = max(2, round((u_hi - u_lo) / step_N) + 1)
    us = np.unique(np.concatenate([np.linspace(u_lo, u_hi, n), [b1, b2]]))
    n = len(us)
    j = np.clip(np.searchsorted(us, pu, side="right") - 1, 0, n - 2)
    lam = (pu - us[j]) / (us[j + 1] - us[j])
    m = len(pu)
    rows = np.zeros((m + (n - 2) + 2, n))
    rows[np.arange(m), j] = 1.0 - lam
    rows[np.arange(m), j + 1] += lam
    rhs = list(pr)
    for i in range(1, n - 1):  # concavity on a non-uniform grid: slope_{i} <= slope_{i−1}
        h0, h1 = us[i] - us[i - 1], us[i + 1] - us[i]
        row = m + i - 1
        rows[row, i - 1], rows[row, i], rows[row, i + 1] = 1.0 / h0, -1.0 / h0 - 1.0 / h1, 1.0 / h1
        rhs.append(0.0)
    for k, ub in enumerate((b1, b2)):  # c(box edge) >= r_box
        rows[m + n - 2 + k, int(np.flatnonzero(us == ub)[0])] = -1.0
        rhs.append(-r_box)
    w = np.zeros(n)  # trapezoid weights: area of the upper half
    w[:-1] += 0.5 * np.diff(us)
    w[1:] += 0.5 * np.diff(us)
    res = linprog(-w, A_ub=rows, b_ub=np.array(rhs), bounds=[(0.0, r_cap)] * n, method="highs")
    if res.status != 0:
        raise RuntimeError(f"controller_limits: LP for the inner polygon failed: {res.message}")
    return us, np.maximum(res.x, 0.0)
