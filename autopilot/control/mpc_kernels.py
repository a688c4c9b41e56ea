"""Compiled (numba) kernels of the incremental MPC's step: condensation, terminal weight,
active-set refinement.

Each kernel computes exactly what its plain-numpy reference in autopilot/control/mpc.py
computes (``IncrementalMpc._condense_reference``, ``IncrementalMpc._terminal_weight_reference``,
``refine_active_set``), in loops over preallocated arrays instead of ~150 small numpy calls;
tests/test_mpc_fast.py pins each against its reference on random LTV models and QPs.
Differences are floating-point reordering only: A^i by plain recursion instead of the reference's
blocked powers, and a hand-written LU with partial pivoting instead of LAPACK's dgesv.

``cache=True`` keeps the compiled code beside this file (``__pycache__``; NUMBA_CACHE_DIR
elsewhere, or numba's user-wide cache when this folder is not writable), so only the first
process after a change compiles: 20 s on the idle 2-core development machine (52-57 s under
load), 0.6 s to load them later (docs/deployment.md); ``scripts/setup.sh`` compiles them once
(``python -m autopilot.control.warm_kernels``). :func:`cache_report` says which it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numba.core.dispatcher import Dispatcher


@dataclass(frozen=True)
class KernelCacheReport:
    """What this process did with the kernels it has run so far: ``compiled`` (kernel,
    signature) pairs compiled here, ``loaded`` from numba's on-disk cache, and the folder
    ``cache_dir`` numba keeps them in ("" when numba does not say)."""

    compiled: int
    loaded: int
    cache_dir: str


def cache_report() -> KernelCacheReport:
    """Count the cache hits and misses of this module's kernels (numba's dispatcher stats)."""
    compiled = loaded = 0
    cache_dir = ""
    for f in list(globals().values()):
        if not isinstance(f, Dispatcher):
            continue
        loaded += sum(f.stats.cache_hits.values())
        compiled += sum(f.stats.cache_misses.values())
        # numba keeps the folder on its cache object (not public API; empty if it moves)
        cache_dir = cache_dir or str(getattr(getattr(f, "_cache", None), "_cache_path", "") or "")
    return KernelCacheReport(compiled, loaded, cache_dir)


@njit(cache=True)
def condense(
    a, b, dx0, y0, dc, out, ext_cols, ref_rows, hi_all, lo_all, qy, sfull, r_diag_full,
    p_term, use_term, rho_zeta, obj_scale, y_free, theta, p_full, q, px,
):
    """Prediction and condensed QP of one step, into the preallocated outputs.

    a (nx, nx), b (nx, 2), dx0 (nx,), y0 (ny,), dc (N_p, nx): the model, as in
    IncrementalMpc._condense_reference. out (ny,): state index of each output; ext_cols
    (n_ext,): the outputs r − r_d, u − u_d, whose reference rows along the horizon are ref_rows
    (n_ext, N_p); hi_all, lo_all (N_c, N_p): the ramp-block indices of Θ; qy (ny,) output
    weights; sfull (2 N_c,) variable scale; r_diag_full (2 N_c,) the ΔU weight on the diagonal;
    p_term (nx + 3, nx + 3): the terminal weight, used when ``use_term``. obj_scale ≤ 0: compute it
    from diag(H) (the first step) and return it. Fills y_free (N_p, ny), theta (ny N_p, 2 N_c),
    p_full (n_z, n_z) and q (n_z,) (both scaled), px (n_z (n_z + 1) / 2,): P's upper
    triangle in CSC order. Returns obj_scale.
    """
    npred = dc.shape[0]
    nx = a.shape[0]
    ny = out.size
    nc = hi_all.shape[0]
    n2 = 2 * nc
    nz = n2 + 1
    # A^i [ΔX_k | B], i = 0 … N_p, by recursion; free response and G_n = Σ_{m≤n} A^m B
    cur = np.empty((nx, 3))
    nxt = np.empty((nx, 3))
    for r in range(nx):
        cur[r, 0] = dx0[r]
        cur[r, 1] = b[r, 0]
        cur[r, 2] = b[r, 1]
    gacc = np.zeros((nx, 2))
    g = np.empty((npred, nx, 2))
    csum = np.zeros(nx)
    yf = y0.copy()
    dxn = np.empty(nx)
    for i in range(npred + 1):
        if i < npred:
            for r in range(nx):
                gacc[r, 0] += cur[r, 1]
                gacc[r, 1] += cur[r, 2]
                g[i, r, 0] = gacc[r, 0]
                g[i, r, 1] = gacc[r, 1]
        if i >= 1:
            for r in range(nx):
                csum[r] += dc[i - 1, r]
                dxn[r] = cur[r, 0] + csum[r]
            for k in range(ny):
                yf[k] += dxn[out[k]]
                y_free[i - 1, k] = yf[k]
        if i < npred:
            for r in range(nx):
                for c in range(3):
                    acc = 0.0
                    for m in range(nx):
                        acc += a[r, m] * cur[m, c]
                    nxt[r, c] = acc
            cur, nxt = nxt, cur
    for e in range(ext_cols.size):
        for i in range(npred):
            y_free[i, ext_cols[e]] -= ref_rows[e, i]
    # CGG[n] = Σ_{m<n} C G_m, n = 0 … N_p
    cgg = np.zeros((npred + 1, ny, 2))
    for n in range(1, npred + 1):
        for k in range(ny):
            cgg[n, k, 0] = cgg[n - 1, k, 0] + g[n - 1, out[k], 0]
            cgg[n, k, 1] = cgg[n - 1, k, 1] + g[n - 1, out[k], 1]
    # Θ (scaled copy ts for the Hessian) and the terminal sensitivity Φ
    ts = np.empty((npred * ny, n2))
    for i in range(npred):
        for j in range(nc):
            hi = hi_all[j, i]
            lo = lo_all[j, i]
            for k in range(ny):
                row = i * ny + k
                for c in range(2):
                    v = cgg[hi, k, c] - cgg[lo, k, c]
                    theta[row, 2 * j + c] = v
                    ts[row, 2 * j + c] = v * sfull[2 * j + c]
    tq = np.empty((npred * ny, n2))
    wy = np.empty(npred * ny)
    for i in range(npred):
        for k in range(ny):
            row = i * ny + k
            wy[row] = qy[k] * y_free[i, k]
            for c in range(n2):
                tq[row, c] = ts[row, c] * qy[k]
    h = np.dot(ts.T, tq)
    gv = np.dot(ts.T, wy)
    for c in range(n2):
        h[c, c] += r_diag_full[c]
    if use_term:
        xi_free = np.empty(nx + 3)
        xi_w = np.empty((nx + 3, n2))
        for r in range(nx):
            xi_free[r] = dxn[r]
        for k in range(3):
            xi_free[nx + k] = y_free[npred - 1, k]
        for j in range(nc):
            hi = hi_all[j, npred - 1]
            lo = lo_all[j, npred - 1]
            for c in range(2):
                col = 2 * j + c
                for r in range(nx):
                    ghi = g[hi - 1, r, c] if hi > 0 else 0.0
                    glo = g[lo - 1, r, c] if lo > 0 else 0.0
                    xi_w[r, col] = (ghi - glo) * sfull[col]
                for k in range(3):
                    xi_w[nx + k, col] = ts[(npred - 1) * ny + k, col]
        pw = np.dot(p_term, xi_w)
        h += np.dot(xi_w.T, pw)
        gv += np.dot(pw.T, xi_free)
    if obj_scale <= 0.0:
        dmax = 0.0
        for c in range(n2):
            dmax = max(dmax, abs(h[c, c]))
        obj_scale = 1.0 / max(dmax, 1e-12)
    for r in range(n2):
        for c in range(n2):
            p_full[r, c] = h[r, c] * obj_scale
        p_full[r, n2] = 0.0
        p_full[n2, r] = 0.0
        q[r] = gv[r] * obj_scale
    p_full[n2, n2] = rho_zeta * obj_scale
    q[n2] = 0.0
    k = 0
    for c in range(nz):
        for r in range(c + 1):
            px[k] = p_full[r, c]
            k += 1
    return obj_scale


@njit(cache=True)
def riccati(p, at, bt, qt, rt, iterations):
    """``iterations`` Riccati steps from P for ξ⁺ = Ãξ + B̃ΔU (Q̃, R̃); the 2 × 2 inverse in
    closed form. Returns (P, ok); ok False when R̃ + B̃ᵀPB̃ is not positive definite or P is not
    finite (the caller then uses Q̃)."""
    for _ in range(iterations):
        pb = np.dot(p, bt)
        s = np.dot(bt.T, pb) + rt
        det = s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0]
        if not det > 0.0:
            return p, False
        inv = np.empty((2, 2))
        inv[0, 0] = s[1, 1] / det
        inv[0, 1] = -s[0, 1] / det
        inv[1, 0] = -s[1, 0] / det
        inv[1, 1] = s[0, 0] / det
        k = np.dot(inv, np.dot(pb.T, at))
        p = qt + np.dot(at.T, np.dot(p, at) - np.dot(pb, k))
        p = 0.5 * (p + p.T)
    return p, bool(np.all(np.isfinite(p)))


@njit(cache=True)
def _lu_solve(m, rhs):
    """Solve m x = rhs by LU with partial pivoting (m, rhs overwritten). Returns (x, ok);
    ok False on an exactly zero pivot (as LAPACK's info > 0)."""
    n = m.shape[0]
    for col in range(n):
        piv = col
        best = abs(m[col, col])
        for r in range(col + 1, n):
            v = abs(m[r, col])
            if v > best:
                best, piv = v, r
        if best == 0.0:
            return rhs, False
        if piv != col:
            for c in range(n):
                m[col, c], m[piv, c] = m[piv, c], m[col, c]
            rhs[col], rhs[piv] = rhs[piv], rhs[col]
        d = m[col, col]
        for r in range(col + 1, n):
            f = m[r, col] / d
            if f != 0.0:
                m[r, col] = f
                for c in range(col + 1, n):
                    m[r, c] -= f * m[col, c]
                rhs[r] -= f * rhs[col]
    for r in range(n - 1, -1, -1):
        acc = rhs[r]
        for c in range(r + 1, n):
            acc -= m[r, c] * rhs[c]
        rhs[r] = acc / m[r, r]
    return rhs, True


@njit(cache=True)
def refine(p, q, a, lo, hi, x, y, max_changes, tol):
    """``refine_active_set`` of autopilot/control/mpc.py, compiled: returns (z, ok, changes)."""
    n = x.size
    nrow = a.shape[0]
    ax = np.dot(a, x)
    lower = np.empty(nrow, dtype=np.bool_)
    upper = np.empty(nrow, dtype=np.bool_)
    lo_chk = np.empty(nrow)
    hi_chk = np.empty(nrow)
    for i in range(nrow):
        lower[i] = (ax[i] - lo[i]) < -y[i]
        upper[i] = ((hi[i] - ax[i]) < y[i]) and not lower[i]
        lo_chk[i] = lo[i] - tol * (1.0 + abs(lo[i]))
        hi_chk[i] = hi[i] + tol * (1.0 + abs(hi[i]))
    qmax = 0.0
    for i in range(n):
        qmax = max(qmax, abs(q[i]))
    sign_tol = tol * (1.0 + qmax)
    idx = np.empty(nrow, dtype=np.int64)
    z = np.zeros(n)
    for change in range(max_changes + 1):
        m = 0
        for i in range(nrow):
            if lower[i] or upper[i]:
                idx[m] = i
                m += 1
        if m > n:  # dependent working rows: singular (LU's last pivot is only rounding)
            return z, False, change
        kkt = np.zeros((n + m, n + m))
        rhs = np.empty(n + m)
        for r in range(n):
            for c in range(n):
                kkt[r, c] = p[r, c]
            rhs[r] = -q[r]
        for w in range(m):
            i = idx[w]
            for c in range(n):
                kkt[n + w, c] = a[i, c]
                kkt[c, n + w] = a[i, c]
            rhs[n + w] = lo[i] if lower[i] else hi[i]
        sol, ok = _lu_solve(kkt, rhs)
        if not ok or not np.all(np.isfinite(sol)):
            return z, False, change
        z = sol[:n].copy()
        az = np.dot(a, z)
        best, ib = -np.inf, -1
        for i in range(nrow):
            if lower[i] or upper[i]:
                continue
            v = max(lo_chk[i] - az[i], az[i] - hi_chk[i])
            if v > best:
                best, ib = v, i
        if ib >= 0 and best > 0.0:
            if az[ib] < lo_chk[ib]:
                lower[ib] = True
            else:
                upper[ib] = True
            continue
        if m:
            jb, wb = 0, -np.inf
            for w in range(m):
                yw = sol[n + w]
                wrong = yw if lower[idx[w]] else -yw
                if wrong > wb:
                    wb, jb = wrong, w
            if wb > sign_tol:
                lower[idx[jb]] = False
                upper[idx[jb]] = False
                continue
        return z, True, change
    return z, False, max_changes


@njit(cache=True)
def error_jacobian(hull, xs, ud, vd, uc, vc, ac):
    """``error_jacobians``' A_c (autopilot/control/mpc.py) at the error state xs (6,), the
    reference's (u_d, v_d) and the current's body components (u_c, v_c), into ac (6, 6)
    (entries it does not set are left as they are: zero in the callers)."""
    m11, m22, m33 = hull[0], hull[1], hull[2]
    x_u, x_uu, y_v, y_vv, y_r, n_v, n_r, n_rr = (
        hull[3], hull[4], hull[5], hull[6], hull[7], hull[8], hull[9], hull[10]
    )
    xe, ye, pe, u, v, r = xs[0], xs[1], xs[2], xs[3], xs[4], xs[5]
    cp, sp_ = np.cos(pe), np.sin(pe)
    ac[0, 1] = r
    ac[0, 2] = ud * sp_ - vd * cp + vc
    ac[0, 3] = 1.0
    ac[0, 5] = ye
    ac[1, 0] = -r
    ac[1, 2] = ud * cp + vd * sp_ - uc
    ac[1, 4] = 1.0
    ac[1, 5] = -xe
    ac[2, 5] = 1.0
    ac[3, 3] = -(x_u + 2.0 * x_uu * abs(u)) / m11
    ac[3, 4] = m22 * r / m11
    ac[3, 5] = m22 * v / m11
    ac[4, 3] = -m11 * r / m22
    ac[4, 4] = -(y_v + 2.0 * y_vv * abs(v)) / m22
    ac[4, 5] = -(m11 * u + y_r) / m22
    ac[5, 3] = (m11 - m22) * v / m33
    ac[5, 4] = ((m11 - m22) * u - n_v) / m33
    ac[5, 5] = -(n_r + 2.0 * n_rr * abs(r)) / m33


@njit(cache=True)
def linearise(hull, x_lin, psi_e, ref, current, use_current, cb, ts, a, b, dc):
    """``step_model``'s model (autopilot/control/mpc.py), compiled: A = I + T_s A_c and
    B = T_s B_c of ``error_jacobians`` at x_lin, and Δc (N_p, 6) = T_s × the change per step of
    ``reference_drift`` along ref (8, N_p + 1). hull = (m11, m22, m33, X_u, X_uu, Y_v, Y_vv,
    Y_r, N_v, N_r, N_rr); current = (north, east) NED, used when ``use_current``; cb = its body
    components (u_c, v_c) for the Jacobian. Fills a, b, dc."""
    m11, m33 = hull[0], hull[2]
    ac = np.zeros((6, 6))
    error_jacobian(hull, x_lin, ref[3, 0], ref[4, 0], cb[0], cb[1], ac)
    for i in range(6):
        for j in range(6):
            a[i, j] = (1.0 if i == j else 0.0) + ts * ac[i, j]
        b[i, 0] = 0.0
        b[i, 1] = 0.0
    b[3, 0] = ts * (1.0 / m11)
    b[5, 1] = ts * (1.0 / m33)
    # reference-driven drift at each sample, differenced
    npred = dc.shape[0]
    c0, s0 = np.cos(psi_e), np.sin(psi_e)
    prev = np.empty(3)
    cur = np.empty(3)
    for i in range(npred + 1):
        ud, vd, rd = ref[3, i], ref[4, i], ref[5, i]
        cur[0] = -ud * c0 - vd * s0
        cur[1] = ud * s0 - vd * c0
        cur[2] = -rd
        if use_current:
            psi = ref[2, i] + psi_e
            c, s_ = np.cos(psi), np.sin(psi)
            cur[0] += current[0] * c + current[1] * s_
            cur[1] += -current[0] * s_ + current[1] * c
        if i > 0:
            for k in range(3):
                dc[i - 1, k] = ts * (cur[k] - prev[k])
            for k in range(3, 6):
                dc[i - 1, k] = 0.0
        for k in range(3):
            prev[k] = cur[k]


@njit(cache=True)
def _rbf_bases(centres, inv_scale, nhw_u, nhw_r, u, v, r, hu, hr):
    z0, z1, z2 = u * inv_scale[0], v * inv_scale[1], r * inv_scale[2]
    for j in range(centres.size):
        c = centres[j]
        d2 = (c - z0) ** 2 + (c - z1) ** 2 + (c - z2) ** 2
        hu[j] = np.exp(d2 * nhw_u)
        hr[j] = np.exp(d2 * nhw_r)


@njit(cache=True)
def rbf_observer(w_u, w_r, hu_prev, hr_prev, have_hprev, hu, hr, centres, inv_scale, nhw_u,
                 nhw_r, prm, propagate, prev, u_hat, r_hat, u, v, r):
    """``RbfDisturbanceObserver.step`` (autopilot/control/observer.py) up to d̂, compiled.

    prm = (m11, m22, m33, X_u, X_uu, N_r, N_rr, N_v, dt, substeps, k_s1, β1, k_u, k_s2, β2,
    k_r, T_s Γ_u, σ_u, T_s Γ_r, σ_r); prev = (u, v, r, τ_u, τ_r) of k − 1, integrated over the
    interval when ``propagate`` with the bases hu_prev, hr_prev there (computed first unless
    ``have_hprev``). Fills hu, hr (the bases at (u, v, r)) and updates w_u, w_r in place.
    Returns (û, r̂, Ŵ_uᵀh_u, Ŵ_rᵀh_r)."""
    m = centres.size
    if propagate:
        up, vp, rp, tau_u, tau_r = prev[0], prev[1], prev[2], prev[3], prev[4]
        if not have_hprev:
            _rbf_bases(centres, inv_scale, nhw_u, nhw_r, up, vp, rp, hu_prev, hr_prev)
        du = 0.0
        dr = 0.0
        for j in range(m):
            du += w_u[j] * hu_prev[j]
            dr += w_r[j] * hr_prev[j]
        m11, m22, m33 = prm[0], prm[1], prm[2]
        fu = (m22 * vp * rp - prm[3] * up - prm[4] * abs(up) * up) / m11
        fr = ((m11 - m22) * up * vp - prm[5] * rp - prm[6] * abs(rp) * rp - prm[7] * vp) / m33
        dt = prm[8]
        uh, rh = u_hat, r_hat
        for _ in range(int(prm[9])):
            eu, er = up - uh, rp - rh
            uh += dt * (fu + tau_u / m11 + du + prm[10] * np.tanh(prm[11] * eu) + prm[12] * eu)
            rh += dt * (fr + tau_r / m33 + dr + prm[13] * np.tanh(prm[14] * er) + prm[15] * er)
        u_hat, r_hat = uh, rh
    u_t = u - u_hat
    r_t = r - r_hat
    _rbf_bases(centres, inv_scale, nhw_u, nhw_r, u, v, r, hu, hr)
    d_u = 0.0
    d_r = 0.0
    for j in range(m):
        w_u[j] += prm[16] * (u_t * hu[j] - prm[17] * w_u[j])
        w_r[j] += prm[18] * (r_t * hr[j] - prm[19] * w_r[j])
    for j in range(m):
        d_u += w_u[j] * hu[j]
        d_r += w_r[j] * hr[j]
    return u_hat, r_hat, d_u, d_r


@njit(cache=True)
def rti_prediction(hull, x0, tau_a0, tau_a_prev, u_prev, u_nom, dx0, extra, ref, ts, alpha,
                   beta, lagged, current, use_current, n_blk, out, y_free, theta, dxn_free, phi,
                   a_last, b_last, x_nom):
    """The real-time-iteration prediction of :class:`~autopilot.control.rti_mpc.RtiMpc`: the
    model run along the nominal inputs ``u_nom`` (N_p, 2) and linearised period by period
    along that run, into the preallocated outputs.

    The model is ``RdoMpcController._model_step``'s (the error kinematics of Eqs. 19–22 and
    the hull of Eq. 17 with its cross damping, Euler at ts) with the reference's column i for
    period i, plus, when ``lagged``, the drives' first-order lag: the delivered input τ_a
    moves by α of the way to the command per period and the hull sees (1 − β) τ_a + β U.
    Every period also gains d, the part of the last increment ``dx0`` the model does not
    explain from x0 (d = ΔX_k − T_s f(X_k, the last period's input): the disturbance, held),
    and ``extra[i]`` (a forecast's change of it). hull as in :func:`linearise`; x0 (6,) the
    error state; tau_a0 / tau_a_prev (2,) the delivered input now and one period ago (ignored
    unless ``lagged``); u_prev (2,) U(k−1); current (2,) NED, used when ``use_current``;
    n_blk (N_p, N_c): how many of block b's per-step moves U_i includes; out (ny,): the state
    index of each output.

    Fills y_free (N_p, ny): the outputs at i = 1 … N_p with every move zero (U_i = u_prev),
    to first order about the run; theta (ny N_p, 2 N_c): their sensitivity to the block moves;
    dxn_free (nx,), phi (nx, 2 N_c): the last increment ΔX_N and its sensitivity (the
    terminal cost's); a_last, b_last: the last period's linearisation (nx = 8 when lagged:
    [X; τ_a], else 6); x_nom (N_p + 1, nx): the run itself."""
    m11, m22, m33 = hull[0], hull[1], hull[2]
    x_u, x_uu, y_v, y_vv, y_r, n_v, n_r, n_rr = (
        hull[3], hull[4], hull[5], hull[6], hull[7], hull[8], hull[9], hull[10]
    )
    npred, nc = u_nom.shape[0], n_blk.shape[1]
    nx = 8 if lagged else 6
    ny = out.shape[0]
    f = np.empty(6)
    ac = np.zeros((6, 6))
    a = np.zeros((nx, nx))
    bm = np.zeros((nx, 2))
    z = np.zeros(nx)
    dz = np.zeros(nx)  # deviation of the run under U_i = u_prev (the free response)
    sens = np.zeros((nx, 2 * nc))
    z_new = np.empty(nx)
    dz_new = np.empty(nx)
    sens_new = np.empty((nx, 2 * nc))
    prev_free = np.empty(nx)
    prev_sens = np.empty((nx, 2 * nc))

    def model(xs, tu, tr, col, f, ac, want_jac):
        # f = Ẋ at xs under (τ_u, τ_r) with the reference's column col; ac = ∂f/∂X
        xe, ye, pe, u, v, r = xs[0], xs[1], xs[2], xs[3], xs[4], xs[5]
        ud, vd, rd = ref[3, col], ref[4, col], ref[5, col]
        cp, sp_ = np.cos(pe), np.sin(pe)
        uc = vc = 0.0
        if use_current:
            psi = ref[2, col] + pe
            c, s_ = np.cos(psi), np.sin(psi)
            uc = current[0] * c + current[1] * s_
            vc = -current[0] * s_ + current[1] * c
        f[0] = u + uc - ud * cp - vd * sp_ + r * ye
        f[1] = v + vc + ud * sp_ - vd * cp - r * xe
        f[2] = r - rd
        f[3] = (tu + m22 * v * r - x_u * u - x_uu * abs(u) * u) / m11
        f[4] = (-m11 * u * r - y_v * v - y_vv * abs(v) * v - y_r * r) / m22
        f[5] = (tr + (m11 - m22) * u * v - n_r * r - n_rr * abs(r) * r - n_v * v) / m33
        if want_jac:
            error_jacobian(hull, xs, ud, vd, uc, vc, ac)

    # d: what the last increment holds beyond the model's step from x0 under the last input
    if lagged:
        tu0 = (1.0 - beta) * tau_a_prev[0] + beta * u_prev[0]
        tr0 = (1.0 - beta) * tau_a_prev[1] + beta * u_prev[1]
    else:
        tu0, tr0 = u_prev[0], u_prev[1]
    model(x0, tu0, tr0, 0, f, ac, False)
    d = np.empty(6)
    for j in range(6):
        d[j] = dx0[j] - ts * f[j]
    for j in range(6):
        z[j] = x0[j]
    if lagged:
        z[6], z[7] = tau_a0[0], tau_a0[1]
    for j in range(nx):
        x_nom[0, j] = z[j]
    bu = 1.0 / m11
    br = 1.0 / m33
    for i in range(npred):
        un0, un1 = u_nom[i, 0], u_nom[i, 1]
        if lagged:
            tu = (1.0 - beta) * z[6] + beta * un0
            tr = (1.0 - beta) * z[7] + beta * un1
        else:
            tu, tr = un0, un1
        model(z, tu, tr, i, f, ac, True)
        # A = ∂z_{i+1}/∂z_i, B = ∂z_{i+1}/∂U_i
        for r_ in range(6):
            for c_ in range(6):
                a[r_, c_] = (1.0 if r_ == c_ else 0.0) + ts * ac[r_, c_]
            bm[r_, 0] = 0.0
            bm[r_, 1] = 0.0
        gain = beta if lagged else 1.0
        bm[3, 0] = ts * gain * bu
        bm[5, 1] = ts * gain * br
        if lagged:
            for r_ in range(6):
                a[r_, 6] = 0.0
                a[r_, 7] = 0.0
            a[3, 6] = ts * (1.0 - beta) * bu
            a[5, 7] = ts * (1.0 - beta) * br
            for r_ in range(6, 8):
                for c_ in range(8):
                    a[r_, c_] = 0.0
            a[6, 6] = 1.0 - alpha
            a[7, 7] = 1.0 - alpha
            bm[6, 0] = alpha
            bm[6, 1] = 0.0
            bm[7, 0] = 0.0
            bm[7, 1] = alpha
        for j in range(6):
            z_new[j] = z[j] + ts * f[j] + d[j] + extra[i, j]
        if lagged:
            z_new[6] = z[6] + alpha * (un0 - z[6])
            z_new[7] = z[7] + alpha * (un1 - z[7])
        du0, du1 = u_prev[0] - un0, u_prev[1] - un1
        for r_ in range(nx):
            acc = bm[r_, 0] * du0 + bm[r_, 1] * du1
            for c_ in range(nx):
                acc += a[r_, c_] * dz[c_]
            dz_new[r_] = acc
            for k in range(2 * nc):
                acc = 0.0
                for c_ in range(nx):
                    acc += a[r_, c_] * sens[c_, k]
                sens_new[r_, k] = acc
            for b_ in range(nc):
                nb = n_blk[i, b_]
                sens_new[r_, 2 * b_] += bm[r_, 0] * nb
                sens_new[r_, 2 * b_ + 1] += bm[r_, 1] * nb
        if i == npred - 1:
            for r_ in range(nx):
                prev_free[r_] = z[r_] + dz[r_]
                for k in range(2 * nc):
                    prev_sens[r_, k] = sens[r_, k]
                for c_ in range(nx):
                    a_last[r_, c_] = a[r_, c_]
                b_last[r_, 0] = bm[r_, 0]
                b_last[r_, 1] = bm[r_, 1]
        for r_ in range(nx):
            z[r_] = z_new[r_]
            dz[r_] = dz_new[r_]
            x_nom[i + 1, r_] = z[r_]
            for k in range(2 * nc):
                sens[r_, k] = sens_new[r_, k]
        for o in range(ny):
            y_free[i, o] = z[out[o]] + dz[out[o]]
            for k in range(2 * nc):
                theta[i * ny + o, k] = sens[out[o], k]
    for r_ in range(nx):
        dxn_free[r_] = z[r_] + dz[r_] - prev_free[r_]
        for k in range(2 * nc):
            phi[r_, k] = sens[r_, k] - prev_sens[r_, k]
