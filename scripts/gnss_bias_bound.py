"""How close can any filter get to the true position with this GNSS receiver? (docs/estimation.md)

Per axis the receiver reports z = p + β + w: white noise w (σ_w) and a slowly wandering error β,
first-order Gauss–Markov (σ_β, τ_β), as `sitl/sensors.py` simulates it. Its Doppler velocity
(σ_v per fix, white) carries p from fix to fix, so only the wander's *changes* are observable; a
constant offset is not. The best linear filter for that (a Kalman filter on the error states
[p̃, β] that knows the receiver's model exactly, started with the position unknown and β from its
stationary prior) still has an error. This prints its RMS over a run of T s (Monte Carlo over
runs; the gain sequence is the same for every run, so the runs are vectorised). It is a bound for
the navigation filter, which has the same β states with the same σ_β and τ_β but also has to
estimate heading and velocity.

It also gives the same bound for station keeping: a LOITER that held its *estimate* perfectly
still moves, in truth, by the change of the estimation error since the hold began.

    .venv/bin/python scripts/gnss_bias_bound.py [--duration-s 200] [--runs 2000] [--seed 1]
        [--hold-s 300] [--filter-age-s 0.4]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from autopilot.config import load_config


def _errors(*, sigma_w_m: float, sigma_b_m: float, tau_b_s: float, sigma_v_m_s: float,
            period_s: float, n_steps: int, shape: tuple[int, ...], seed: int):
    """Run the filter above on ``shape`` independent axes for ``n_steps`` fixes; yield, after
    each fix, the position errors (array of ``shape``, m) and the filter's position variance."""
    rng = np.random.default_rng(seed)
    phi = math.exp(-period_s / tau_b_s)
    f = np.array([[1.0, 0.0], [0.0, phi]])
    q = np.diag([(sigma_v_m_s * period_s) ** 2, sigma_b_m**2 * (1.0 - phi**2)])
    h = np.array([1.0, 1.0])
    p = np.diag([1e8, sigma_b_m**2])  # position unknown, β stationary
    beta = rng.normal(0.0, sigma_b_m, shape)  # the receiver's
    x = np.zeros((*shape, 2))  # the filter's error estimates [p_est − p, β_est]
    for _ in range(n_steps):
        beta = phi * beta + sigma_b_m * math.sqrt(1.0 - phi**2) * rng.normal(size=shape)
        x = x @ f.T
        x[..., 0] += sigma_v_m_s * period_s * rng.normal(size=shape)  # velocity error integrated
        p = f @ p @ f.T + q
        k = p @ h / (h @ p @ h + sigma_w_m**2)
        innov = beta + sigma_w_m * rng.normal(size=shape) - x @ h
        x = x + innov[..., None] * k
        p = p - np.outer(k, h @ p)
        yield x[..., 0], float(p[0, 0])


def rms_position_error_m(*, sigma_w_m: float, sigma_b_m: float, tau_b_s: float,
                         sigma_v_m_s: float, period_s: float, duration_s: float, runs: int,
                         seed: int = 1) -> tuple[np.ndarray, float, np.ndarray]:
    """The filter above over ``runs`` runs of ``duration_s``: per-axis RMS error over each run
    (runs,) in m; the filter's own position variance at the end, m²; each run's final position
    error (runs,) in m (its spread must match that variance: the filter knows the model)."""
    sq = np.zeros(runs)
    n = round(duration_s / period_s)
    last = (np.zeros(runs), 0.0)
    for last in _errors(sigma_w_m=sigma_w_m, sigma_b_m=sigma_b_m, tau_b_s=tau_b_s,
                        sigma_v_m_s=sigma_v_m_s, period_s=period_s, n_steps=n,
                        shape=(runs,), seed=seed):
        sq += last[0] ** 2
    return np.sqrt(sq / n), last[1], last[0].copy()


def hold_p95_m(*, sigma_w_m: float, sigma_b_m: float, tau_b_s: float, sigma_v_m_s: float,
               period_s: float, filter_age_s: float, hold_s: float, runs: int,
               seed: int = 1) -> np.ndarray:
    """A perfect station keeper that holds the *estimate* at the point it had when the hold
    began, ``filter_age_s`` after the filter's first fix: its true distance from where it
    really was then is |e(t) − e(t₀)|, e the 2-D estimation error. Returns each run's p95 of
    that distance over ``hold_s`` (runs,), m — what `usv-demo --loiter-s` reports as
    ``p95_distance_m``, with the controller's own share taken out."""
    n0 = max(1, round(filter_age_s / period_s))
    n = n0 + round(hold_s / period_s)
    d, e0 = [], None
    for k, (e, _) in enumerate(_errors(sigma_w_m=sigma_w_m, sigma_b_m=sigma_b_m,
                                       tau_b_s=tau_b_s, sigma_v_m_s=sigma_v_m_s,
                                       period_s=period_s, n_steps=n, shape=(runs, 2),
                                       seed=seed), start=1):
        if k == n0:
            e0 = e.copy()
        if k >= n0:
            d.append(np.hypot(*(e - e0).T))
    return np.percentile(np.array(d), 95, axis=0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=200.0, help="run length (Test 1: 200)")
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--hold-s", type=float, default=300.0, help="LOITER hold (issue 10: 300)")
    ap.add_argument("--filter-age-s", type=float, default=0.4,
                    help="time from the first fix to the hold (usv-demo --loiter-s: 0.4)")
    a = ap.parse_args(argv)
    g = load_config().sensors.gnss
    for sv in (g.sog_noise_m_s, 2.0 * g.sog_noise_m_s):
        e, _, _ = rms_position_error_m(sigma_w_m=g.position_noise_m, sigma_b_m=g.bias_sigma_m,
                                 tau_b_s=g.bias_time_constant_s, sigma_v_m_s=sv,
                                 period_s=1.0 / g.rate_hz, duration_s=a.duration_s, runs=a.runs,
                                 seed=a.seed)
        ms = float(np.mean(e**2))
        print(f"{a.duration_s:g} s runs, velocity σ {sv:g} m/s: per-axis RMS {math.sqrt(ms):.2f} m"
              f" (horizontal {math.sqrt(2 * ms):.2f} m), median run {np.median(e):.2f} m, "
              f"receiver alone {math.hypot(g.position_noise_m, g.bias_sigma_m):.2f} m per axis")
    for age in (a.filter_age_s, 60.0):
        p95 = hold_p95_m(sigma_w_m=g.position_noise_m, sigma_b_m=g.bias_sigma_m,
                         tau_b_s=g.bias_time_constant_s, sigma_v_m_s=g.sog_noise_m_s,
                         period_s=1.0 / g.rate_hz, filter_age_s=age, hold_s=a.hold_s,
                         runs=a.runs, seed=a.seed)
        print(f"a perfect hold of the estimate for {a.hold_s:g} s, begun {age:g} s after the "
              f"first fix: p95 of the true distance median {np.median(p95):.2f} m "
              f"(10–90 % {np.percentile(p95, 10):.2f}–{np.percentile(p95, 90):.2f} m), "
              f"≤ 3 m in {100 * np.mean(p95 <= 3.0):.0f} % of runs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
