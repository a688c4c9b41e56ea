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

    .venv/bin/python scripts/gnss_bias_bound.py [--duration-s 200] [--runs 2000] [--seed 1]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from autopilot.config import load_config


def rms_position_error_m(*, sigma_w_m: float, sigma_b_m: float, tau_b_s: float,
                         sigma_v_m_s: float, period_s: float, duration_s: float, runs: int,
                         seed: int = 1) -> tuple[np.ndarray, float, np.ndarray]:
    """The filter above over ``runs`` runs of ``duration_s``: per-axis RMS error over each run
    (runs,) in m; the filter's own position variance at the end, m²; each run's final position
    error (runs,) in m (its spread must match that variance: the filter knows the model)."""
    rng = np.random.default_rng(seed)
    phi = math.exp(-period_s / tau_b_s)
    f = np.array([[1.0, 0.0], [0.0, phi]])
    q = np.diag([(sigma_v_m_s * period_s) ** 2, sigma_b_m**2 * (1.0 - phi**2)])
    h = np.array([1.0, 1.0])
    p = np.diag([1e8, sigma_b_m**2])  # position unknown, β stationary
    beta = rng.normal(0.0, sigma_b_m, runs)  # the receiver's
    x = np.zeros((runs, 2))  # the filter's error estimates [p_est − p, β_est]
    sq = np.zeros(runs)
    n = round(duration_s / period_s)
    for _ in range(n):
        beta = phi * beta + sigma_b_m * math.sqrt(1.0 - phi**2) * rng.normal(size=runs)
        x = x @ f.T
        x[:, 0] += sigma_v_m_s * period_s * rng.normal(size=runs)  # velocity error integrated
        p = f @ p @ f.T + q
        s = h @ p @ h + sigma_w_m**2
        k = p @ h / s
        innov = beta + sigma_w_m * rng.normal(size=runs) - x @ h
        x = x + np.outer(innov, k)
        p = p - np.outer(k, h @ p)
        sq += x[:, 0] ** 2
    return np.sqrt(sq / n), float(p[0, 0]), x[:, 0].copy()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=200.0, help="run length (Test 1: 200)")
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1)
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
