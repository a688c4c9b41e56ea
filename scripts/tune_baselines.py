"""Tune the ASMC and LOS-PID baselines by a small Nelder–Mead search on the realised cost.

Usage::

    .venv/bin/python scripts/tune_baselines.py [--controller asmc|los-pid|both] [--maxfev N]
        [--evaluate-only] [--config config/baselines.yaml]

The loop is our own lockstep simulation, independent of sitl/: the nominal hull of
config/explorer.yaml integrated with RK4 at 0.01 s on autopilot.vessel.nu_dot_decoupled +
eta_dot, the controller's input held over its 0.1 s period, X(0) = [5, 2, 0, 0, 0, 0]
(x_e = 5 m, y_e = 2 m, ψ_e = 0, at rest). The cost is the paper's Table 4 metric (Eq. 33
realised): J = Σ_k e_kᵀ Q e_k + ΔU_kᵀ R ΔU_k with Q = diag(1e3, 1e3, 5e3), R = diag(0.1, 0.1),
e_k = (x_e, y_e, ψ_e) at the control instants t_k = kT, k = 0…N−1, ΔU_k = U_k − U_{k−1} the
step change of the applied input in N and N·m, U_{−1} = 0 (the boat starts with idle thrusters).

The search minimises Σ log J over six runs — Tests 1 and 2, each in calm water and under a
constant body-frame disturbance of 300 N surge, 600 N sway, 1500 N·m yaw, and of the same with
sway and yaw mirrored (−600 N, −1500 N·m) — i.e. the geometric mean of the six costs, so the
5 m/s test does not swamp the 1 m/s one. A run that loses the track
(final |p − p_d| > 50 m, or non-finite state) scores 1e12. The printed table goes into
docs/baselines.md.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from autopilot.config import load_config
from autopilot.control.asmc import AsmcController, AsmcParams
from autopilot.control.base import InputLimits
from autopilot.control.baselines import load_baselines_config
from autopilot.control.los_pid import LosPidController, LosPidParams
from autopilot.messages import VesselState
from autopilot.trajectory import (
    Trajectory,
    curvature_reference,
    initial_pose_from_error,
    sinusoid_reference,
)
from autopilot.vessel import HullParams, eta_dot, nu_dot_decoupled
from sitl.scenarios import input_limits

Q_DIAG = (1e3, 1e3, 5e3)
R_DIAG = (0.1, 0.1)
X0_ERROR = (5.0, 2.0, 0.0)  # x_e, y_e, ψ_e at t = 0; at rest
DISTURBANCE_BODY = (300.0, 600.0, 1500.0)  # N, N, N·m
# The same magnitudes with sway and yaw mirrored: the first search, on the four calm/disturbed
# runs alone, settled next to gains that lost Test 2 under this one (docs/baselines.md).
MIRRORED_BODY = (300.0, -600.0, -1500.0)
PLANT_STEP_S = 0.01
LOST_TRACK_M = 50.0


@dataclass
class RunResult:
    cost: float  # Σ J_k
    error_cost: float  # Σ e_kᵀ Q e_k alone
    rms_cross_track_m: float  # RMS of y_e over the whole run
    rms_cross_track_steady_m: float  # RMS of y_e over the second half of the run
    max_abs_cross_track_m: float
    rms_heading_error_rad: float
    final_error_m: float  # |p − p_d| at the end
    lost_track: bool
    sat_fraction_u: float
    sat_fraction_r: float
    step_us_median: float
    step_us_p99: float
    steps: int
    tau_u_N: np.ndarray
    tau_r_Nm: np.ndarray


def input_limits_from_config() -> InputLimits:
    """The limits every controller runs with in the scenarios: the box inside Table 2 ∩ the
    thrusters' attainable set, and Table 2's rates (``sitl.scenarios.input_limits``)."""
    return input_limits(load_config())


def simulate(
    controller,
    traj: Trajectory,
    plant: HullParams,
    duration_s: float,
    disturbance_body: tuple[float, float, float] = (0.0, 0.0, 0.0),
    x0_error: tuple[float, float, float] = X0_ERROR,
    nu0: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> RunResult:
    """Lockstep run: controller every ``controller.period_s``, RK4 plant at 0.01 s in between."""
    period = controller.period_s
    sub = round(period / PLANT_STEP_S)
    h = period / sub
    ref0 = traj.sample(0.0)
    eta = np.array(initial_pose_from_error(ref0, *x0_error))
    nu = np.array(nu0, dtype=float)
    n = round(duration_s / period)
    du_, dv_, dr_ = disturbance_body
    prev = None
    u_prev = (0.0, 0.0)
    cost = err_cost = 0.0
    ye = np.empty(n)
    pe = np.empty(n)
    tu = np.empty(n)
    tr = np.empty(n)
    sat_u = sat_r = 0
    times = np.empty(n)
    lost = False
    for k in range(n):
        t = k * period
        st = VesselState.from_arrays(t, eta, nu)
        ref = traj.sample(t)
        dx, dy = eta[0] - ref.x_m, eta[1] - ref.y_m
        c, s = math.cos(eta[2]), math.sin(eta[2])
        x_e, y_e = c * dx + s * dy, -s * dx + c * dy
        psi_e = (eta[2] - ref.psi_rad + math.pi) % (2 * math.pi) - math.pi
        t0 = time.perf_counter()
        out = controller.step(t, st, traj, prev)
        times[k] = time.perf_counter() - t0
        U = (out.demand.tau_u_N, out.demand.tau_r_Nm)
        e_c = Q_DIAG[0] * x_e**2 + Q_DIAG[1] * y_e**2 + Q_DIAG[2] * psi_e**2
        err_cost += e_c
        cost += e_c + R_DIAG[0] * (U[0] - u_prev[0]) ** 2 + R_DIAG[1] * (U[1] - u_prev[1]) ** 2
        u_prev = U
        prev = out.demand
        ye[k], pe[k], tu[k], tr[k] = y_e, psi_e, U[0], U[1]
        sat_u += bool(out.status.get("saturated_u", False))
        sat_r += bool(out.status.get("saturated_r", False))
        tau = np.array([U[0] + du_, dv_, U[1] + dr_])
        for _ in range(sub):
            k1n = nu_dot_decoupled(plant, nu, tau)
            k1e = eta_dot(eta, nu)
            n2 = nu + 0.5 * h * k1n
            k2n = nu_dot_decoupled(plant, n2, tau)
            k2e = eta_dot(eta + 0.5 * h * k1e, n2)
            n3 = nu + 0.5 * h * k2n
            k3n = nu_dot_decoupled(plant, n3, tau)
            k3e = eta_dot(eta + 0.5 * h * k2e, n3)
            n4 = nu + h * k3n
            k4n = nu_dot_decoupled(plant, n4, tau)
            k4e = eta_dot(eta + h * k3e, n4)
            nu = nu + h / 6.0 * (k1n + 2 * k2n + 2 * k3n + k4n)
            eta = eta + h / 6.0 * (k1e + 2 * k2e + 2 * k3e + k4e)
        if not (np.all(np.isfinite(nu)) and np.all(np.isfinite(eta))) or abs(nu[0]) > 50:
            lost = True
            n = k + 1
            break
    ref = traj.sample(n * period)
    final = math.hypot(eta[0] - ref.x_m, eta[1] - ref.y_m) if not lost else math.inf
    lost = lost or final > LOST_TRACK_M
    ye, pe, tu, tr, times = ye[:n], pe[:n], tu[:n], tr[:n], times[:n]
    half = ye[n // 2 :]
    return RunResult(
        cost=cost,
        error_cost=err_cost,
        rms_cross_track_m=float(np.sqrt(np.mean(ye**2))),
        rms_cross_track_steady_m=float(np.sqrt(np.mean(half**2))),
        max_abs_cross_track_m=float(np.max(np.abs(ye))),
        rms_heading_error_rad=float(np.sqrt(np.mean(pe**2))),
        final_error_m=final,
        lost_track=lost,
        sat_fraction_u=sat_u / n,
        sat_fraction_r=sat_r / n,
        step_us_median=float(np.median(times) * 1e6),
        step_us_p99=float(np.percentile(times, 99) * 1e6),
        steps=n,
        tau_u_N=tu,
        tau_r_Nm=tr,
    )


CASES = (
    ("test1", "calm"),
    ("test1", "disturbed"),
    ("test1", "mirrored"),
    ("test2", "calm"),
    ("test2", "disturbed"),
    ("test2", "mirrored"),
)
DURATION_S = {"test1": 200.0, "test2": 250.0}


def _traj(test: str) -> Trajectory:
    return sinusoid_reference() if test == "test1" else curvature_reference()


TRAJS: dict[str, Trajectory] = {}


def run_case(make, test: str, dist: str, hull: HullParams) -> RunResult:
    if test not in TRAJS:
        TRAJS[test] = _traj(test)
    d = {"calm": (0.0, 0.0, 0.0), "disturbed": DISTURBANCE_BODY, "mirrored": MIRRORED_BODY}[dist]
    return simulate(make(), TRAJS[test], hull, DURATION_S[test], d)


# The 2–4 gains each search moves, with the (log-)scaling used by the optimiser.
SEARCH = {
    "asmc": (
        "heading_lambda_per_s",
        "approach_speed_along_m_s",
        "approach_speed_cross_m_s",
        "approach_distance_cross_m",
    ),
    "los-pid": (
        "heading_gain_per_s",
        "yaw_rate_bandwidth_rad_s",
        "sideslip_gain_kg",
        "along_track_gain_per_s",
    ),
}


def _factory(name: str, hull: HullParams, limits: InputLimits, params):
    cls = AsmcController if name == "asmc" else LosPidController
    return lambda: cls(hull, limits, params)


def objective_runs(name: str, params, hull: HullParams, limits: InputLimits):
    make = _factory(name, hull, limits, params)
    return [run_case(make, t, d, hull) for t, d in CASES]


def score(results: list[RunResult]) -> float:
    return float(sum(math.log(1e12 if r.lost_track else r.cost) for r in results))


def tune(name: str, base, hull: HullParams, limits: InputLimits, maxfev: int):
    keys = SEARCH[name]
    x0 = np.log([getattr(base, k) for k in keys])
    model = AsmcParams if name == "asmc" else LosPidParams
    history: list[tuple[float, dict]] = []

    def f(z: np.ndarray) -> float:
        vals = {k: float(math.exp(v)) for k, v in zip(keys, z, strict=True)}
        try:
            params = model.model_validate({**base.model_dump(), **vals})
        except Exception:  # outside the schema's range: infeasible point for the search
            return 1e3
        sc = score(objective_runs(name, params, hull, limits))
        history.append((sc, vals))
        print(f"  [{len(history):3d}] score {sc:9.4f}  "
              + "  ".join(f"{k}={v:.4g}" for k, v in vals.items()), flush=True)
        return sc

    res = minimize(f, x0, method="Nelder-Mead",
                   options={"maxfev": maxfev, "xatol": 0.02, "fatol": 1e-3,
                            "initial_simplex": _simplex(x0)})
    best = {k: float(math.exp(v)) for k, v in zip(keys, res.x, strict=True)}
    return model.model_validate({**base.model_dump(), **best}), history


def _simplex(x0: np.ndarray) -> np.ndarray:
    # ±35 % steps in log space: wide enough to leave the starting basin, small enough to keep
    # every vertex inside the schema's ranges.
    pts = [x0]
    for i in range(len(x0)):
        z = x0.copy()
        z[i] += math.log(1.35)
        pts.append(z)
    return np.array(pts)


def report(name: str, params, hull: HullParams, limits: InputLimits) -> None:
    rs = objective_runs(name, params, hull, limits)
    print(f"\n{name}: score Σlog J = {score(rs):.4f}")
    print("| test | water | Σ J | error term | RMS y_e (m) | RMS y_e 2nd half (m) | max |y_e| (m) "
          "| RMS ψ_e (rad) | final |p−p_d| (m) | lost | sat τ_u / τ_r | step µs (median) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (t, d), r in zip(CASES, rs, strict=True):
        print(f"| {t} | {d} | {r.cost:,.0f} | {r.error_cost:,.0f} | {r.rms_cross_track_m:.3f} | "
              f"{r.rms_cross_track_steady_m:.3f} | {r.max_abs_cross_track_m:.2f} | "
              f"{r.rms_heading_error_rad:.4f} | {r.final_error_m:.2f} | {r.lost_track} | "
              f"{r.sat_fraction_u:.1%} / {r.sat_fraction_r:.1%} | {r.step_us_median:.1f} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controller", choices=("asmc", "los-pid", "both"), default="both")
    ap.add_argument("--maxfev", type=int, default=60)
    ap.add_argument("--evaluate-only", action="store_true",
                    help="only report the configured parameters, no search")
    ap.add_argument("--config", default=None, help="baselines YAML (default config/baselines.yaml)")
    ap.add_argument("--bench", action="store_true",
                    help="only time controller.step over a closed-loop Test 1 run (2000 steps)")
    ap.add_argument("--perturbed", action="store_true",
                    help="only run Tests 1 and 2 on the 10 %%-perturbed plant (not tuned for)")
    args = ap.parse_args(argv)
    cfg = load_baselines_config(args.config)
    hull = HullParams.from_config(load_config().vessel)
    limits = input_limits_from_config()
    names = ("asmc", "los-pid") if args.controller == "both" else (args.controller,)
    for name in names:
        base = cfg.asmc if name == "asmc" else cfg.los_pid
        if args.bench:
            r = run_case(_factory(name, hull, limits, base), "test1", "calm", hull)
            print(f"{name}: controller.step over {r.steps} closed-loop steps: median "
                  f"{r.step_us_median:.1f} µs, p99 {r.step_us_p99:.1f} µs")
            continue
        if args.evaluate_only:
            report(name, base, hull, limits)
            continue
        if args.perturbed:
            plant = hull.perturbed(0.1)
            make = _factory(name, hull, limits, base)  # nominal model inside the controller
            for test in ("test1", "test2"):
                for dist in ("calm", "disturbed"):
                    d = DISTURBANCE_BODY if dist == "disturbed" else (0.0, 0.0, 0.0)
                    r = simulate(make(), _traj(test), plant, DURATION_S[test], d)
                    print(f"{name} {test} perturbed-10% {dist}: J = {r.cost:,.0f}, steady RMS "
                          f"y_e {r.rms_cross_track_steady_m:.3f} m, lost {r.lost_track}")
            continue
        print(f"\n== {name}: Nelder–Mead over {SEARCH[name]} (log scale), maxfev {args.maxfev}")
        report(name, base, hull, limits)
        best, hist = tune(name, base, hull, limits, args.maxfev)
        print(f"\n{name}: best after {len(hist)} evaluations:")
        for k in SEARCH[name]:
            print(f"  {k}: {getattr(best, k):.4g}")
        report(name, best, hull, limits)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = ["RunResult", "replace", "simulate"]
