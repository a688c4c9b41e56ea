"""Plot the attainable (τ_u, τ_r) sets of the Explorer thrusters; optionally benchmark.

    .venv/bin/python scripts/plot_attainable_set.py [--config FILE] [--out FILE.png]
    .venv/bin/python scripts/plot_attainable_set.py --numbers     # the figures quoted in the docs
    .venv/bin/python scripts/plot_attainable_set.py --bench       # allocation timing per call

Left: Table 2's box, the τ_v = 0 (differential-thrust) parallelogram, the set reachable with the
rudders, and the controller limits (polygon and box). Right: the least side force |τ_v| the
allocation has to accept for each (τ_u, τ_r). The benchmark lives here, not in autopilot/,
because nothing under autopilot/ reads the wall clock.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from autopilot.allocation import Allocator, ThrusterGeometry, thruster_wrench  # noqa: E402
from autopilot.attainable_set import (  # noqa: E402
    controller_limits,
    differential_polygon,
    min_side_force_N,
    rudder_boundary,
)
from autopilot.config import load_config  # noqa: E402
from autopilot.messages import ActuatorCommand  # noqa: E402


def numbers(cfg, alloc: Allocator) -> None:
    geom = alloc.geom
    F, R = geom.max_forward_thrust_N, geom.max_reverse_thrust_N
    b = geom.half_spacing_m
    print(f"differential only (τ_v = 0): τ_u ∈ [{-2 * R:.0f}, {2 * F:.0f}] N, "
          f"|τ_r| <= {b * (F + R):.0f} N·m at τ_u = {F - R:.0f} N, {b * 2 * R:.0f} N·m at τ_u = 0")
    for u in (-8000.0, -5000.0, 0.0, 1000.0, 3375.0, 5000.0, 10000.0, 12000.0):
        xp, xs, tv = alloc._solve_max(u)
        print(f"  with rudders: max |τ_r|({u:7.0f} N) = {alloc.max_yaw_Nm(u):8.0f} N·m, "
              f"τ_v = {abs(tv):6.0f} N  (X_p = {xp:6.0f}, X_s = {xs:6.0f})")
    print(f"  peak: {alloc._r_peak:.1f} N·m at τ_u = {alloc._u_peak:.1f} N; Table 2: "
          f"{cfg.limits.tau_r_max_Nm:.0f} N·m")
    for mode, rng_ in (("rudder", None), ("differential", None), ("rudder", (-2000.0, 12000.0))):
        lim = controller_limits(cfg, mode, alloc, rng_)
        print(f"controller limits ({mode}, τ_u range {rng_}): box τ_u ∈ [{lim.tau_u_min_N:.0f}, "
              f"{lim.tau_u_max_N:.0f}] N, |τ_r| <= {lim.tau_r_max_Nm:.0f} N·m; polygon "
              f"{len(lim.b)} rows, vertices:")
        print("   ", [(round(u), round(r)) for u, r in lim.vertices if r >= 0])
    for u, r in ((1000.0, 5000.0), (3375.0, 10000.0), (3375.0, 16080.0), (0.0, 20000.0)):
        print(f"  least |τ_v| at ({u:.0f} N, {r:.0f} N·m): {min_side_force_N(alloc, u, r):.0f} N")


def plot(cfg, alloc: Allocator, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle

    geom = alloc.geom
    lim = controller_limits(cfg, "rudder", alloc)
    t2 = cfg.limits
    bnd = rudder_boundary(alloc, n=461)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5.0), constrained_layout=True)
    k = 1e-3
    poly = bnd.polygon() * k
    ax.fill(poly[:, 0], poly[:, 1], color="tab:blue", alpha=0.15, lw=0)
    ax.plot(poly[:, 0], poly[:, 1], color="tab:blue", lw=1.5, label="attainable with rudders")
    dp = np.vstack([differential_polygon(geom), differential_polygon(geom)[:1]]) * k
    ax.fill(dp[:, 0], dp[:, 1], color="tab:green", alpha=0.35, lw=0)
    ax.plot(dp[:, 0], dp[:, 1], color="tab:green", lw=1.5, label="attainable with τ_v = 0")
    ax.add_patch(Rectangle(
        (t2.tau_u_min_N * k, -t2.tau_r_max_Nm * k), (t2.tau_u_max_N - t2.tau_u_min_N) * k,
        2 * t2.tau_r_max_Nm * k, fill=False, ls="--", color="k", lw=1.2, label="Table 2",
    ))
    ax.add_patch(Polygon(lim.vertices * k, closed=True, fill=False, color="tab:red", lw=2.0,
                         label="controller polygon A·U ≤ b"))
    ax.add_patch(Rectangle(
        (lim.tau_u_min_N * k, -lim.tau_r_max_Nm * k), (lim.tau_u_max_N - lim.tau_u_min_N) * k,
        2 * lim.tau_r_max_Nm * k, fill=False, ls=":", color="tab:red", lw=2.0,
        label="controller box",
    ))
    ax.plot([alloc._u_peak * k], [alloc._r_peak * k], "o", color="tab:blue", ms=4)
    ax.annotate(f"peak {alloc._r_peak * k:.1f} kN·m", (alloc._u_peak * k, alloc._r_peak * k),
                xytext=(4, 8), textcoords="offset points", fontsize=8)
    ax.set_xlabel("τ_u  [kN]")
    ax.set_ylabel("τ_r  [kN·m]")
    ax.set_title("Attainable (τ_u, τ_r): Explorer thrusters vs Table 2")
    ax.set_xlim(-11.5, 14.5)
    ax.set_ylim(-50, 50)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)

    us = np.linspace(alloc.tau_u_min_N, alloc.tau_u_max_N, 116)
    rs = np.linspace(0.0, alloc._r_peak * 1.02, 100)
    tv = np.array([[min_side_force_N(alloc, float(u), float(r)) for u in us] for r in rs])
    tv = np.where(np.isfinite(tv), tv, np.nan)
    uu, rr = np.meshgrid(us * k, rs * k)
    cs = ax2.contourf(uu, rr, tv * k, levels=np.arange(0.0, 7.51, 0.5), cmap="viridis")
    ax2.contour(uu, rr, tv * k, levels=[1e-9, 2.0, 4.0, 6.0], colors="w", linewidths=0.6)
    fig.colorbar(cs, ax=ax2, label="least |τ_v| the allocation accepts  [kN]")
    ax2.plot(bnd.tau_u_N * k, bnd.tau_r_max_Nm * k, color="tab:blue", lw=1.5)
    ax2.plot(dp[:, 0], dp[:, 1], color="tab:green", lw=1.5)
    ax2.plot(
        [lim.tau_u_min_N * k, lim.tau_u_min_N * k, lim.tau_u_max_N * k, lim.tau_u_max_N * k],
        [0, lim.tau_r_max_Nm * k, lim.tau_r_max_Nm * k, 0], ":", color="tab:red", lw=2.0,
    )
    ax2.set_xlabel("τ_u  [kN]")
    ax2.set_ylabel("τ_r  [kN·m]   (τ_r < 0 is the mirror image, τ_v → −τ_v)")
    ax2.set_title("Side-force cost of yaw beyond differential thrust")
    ax2.set_xlim(-11.5, 14.5)
    ax2.set_ylim(0, 40)
    ax2.grid(alpha=0.3)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} kB)")


def bench(cfg, alloc: Allocator, n: int, seed: int) -> None:
    geom = alloc.geom
    rng = np.random.default_rng(seed)
    lim = controller_limits(cfg, "rudder", alloc)
    F, R, a = geom.max_forward_thrust_N, geom.max_reverse_thrust_N, geom.rudder_max_angle_rad
    poly = differential_polygon(geom)

    def box():
        return (float(rng.uniform(lim.tau_u_min_N, lim.tau_u_max_N)),
                float(rng.uniform(-lim.tau_r_max_Nm, lim.tau_r_max_Nm)), None, None)

    def diff():
        u, r = rng.dirichlet(np.ones(4)) @ poly
        return float(u), float(r), None, None

    def rudder():
        while True:
            u, r, _, _ = box()
            if min_side_force_N(alloc, u, r) > 0.0:
                return u, r, None, None

    def outside():
        return float(rng.uniform(-3e4, 3e4)), float(rng.uniform(-1e5, 1e5)), None, None

    def rated():
        u, r, _, _ = box()
        prev = ActuatorCommand(0.0, float(rng.uniform(-R, F)), float(rng.uniform(-R, F)),
                               float(rng.uniform(-a, a)), float(rng.uniform(-a, a)))
        return u, r, prev, 0.1

    print(f"allocation benchmark, {n} calls per class, seed {seed} (µs per call)")
    for name, gen in (("τ_v = 0 (differential)", diff), ("rudders needed", rudder),
                      ("controller box, uniform", box), ("controller box, random prev", rated),
                      ("far outside the set", outside)):
        cases = [gen() for _ in range(n)]
        ts = np.empty(n)
        gc.disable()
        for i, (u, r, prev, dt) in enumerate(cases):
            t0 = time.perf_counter_ns()
            alloc.allocate(0.0, u, r, prev, dt)
            ts[i] = time.perf_counter_ns() - t0
        gc.enable()
        ts *= 1e-3
        print(f"  {name:28s} median {np.median(ts):6.1f}  p90 {np.percentile(ts, 90):6.1f}  "
              f"p99 {np.percentile(ts, 99):7.1f}  max {ts.max():7.1f}")
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        thruster_wrench(geom, 3000.0, 2000.0, 0.1, -0.2)
        ts[i] = time.perf_counter_ns() - t0
    print(f"  {'thruster_wrench':28s} median {np.median(ts) * 1e-3:6.2f}")
    t0 = time.perf_counter()
    Allocator(geom)
    print(f"  Allocator() construction {1e3 * (time.perf_counter() - t0):.0f} ms, "
          f"controller_limits() {1e3 * _timed(lambda: controller_limits(cfg, 'rudder')):.0f} ms")


def _timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="config file (default config/explorer.yaml)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "img" / "attainable_set.png"))
    ap.add_argument("--numbers", action="store_true", help="print the figures the docs quote")
    ap.add_argument("--bench", action="store_true", help="time Allocator.allocate per call")
    ap.add_argument("--n", type=int, default=5000, help="benchmark calls per class")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    if args.numbers:
        numbers(cfg, alloc)
    if args.bench:
        bench(cfg, alloc, args.n, args.seed)
    if not (args.numbers or args.bench):
        plot(cfg, alloc, Path(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
