"""The robustness frontier: the largest disturbance scale at which each controller holds the
track on ≥ 90 % of seeds, per test, on top of the Dask sweep (sitl/sweep.py).

    usv-sim frontier [--tests LIST] [--controllers LIST] [--seeds N] [--scales LIST]
                     [--axes all,current,wind,waves] [--speeds 2,3,4,5] [--json FILE]
                     [--plots DIR] [--out RUNS.csv] [--scheduler ADDRESS]

Axes: ``all`` scales current, wind and waves together from the default; ``current``, ``wind``
and ``waves`` scale that component *alone* (the other two off; sitl/disturbance.py). The speed
frontier runs Test 2 with u_d replaced by each ``--speeds`` value (same r_d(t)) under the
default disturbance times ``--speed-scale``.

The scales are walked upwards, one sweep per level: a (test, controller, axis) whose held
fraction falls below the threshold at a level is not run at the levels above it (assumed lost
there too; its held fraction there is reported as null, "not run"). ``frontier_scale`` is the
largest level of the unbroken run of held levels from the smallest; null if even the smallest
level is lost. Every run is one row of the sweep table ``--out``, so a repeated call resumes.
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from autopilot.config import ExplorerConfig
from sitl.disturbance import scale_tuple
from sitl.scenarios import CONTROLLERS, SCENARIOS
from sitl.sweep import Run, SweepSpec, make_client, read_table, run_sweep


def _check(args: argparse.Namespace) -> None:
    bad = [t for t in args.tests if t not in SCENARIOS]
    if bad:
        raise ValueError(f"unknown test(s) {bad}; allowed: {sorted(SCENARIOS)}")
    bad = [c for c in args.controllers if c not in CONTROLLERS]
    if bad:
        raise ValueError(f"unknown controller(s) {bad}; allowed: {list(CONTROLLERS)}")
    bad = [a for a in args.axes if a not in ("all", "current", "wind", "waves")]
    if bad:
        raise ValueError(f"unknown axis/axes {bad}; allowed: all, current, wind, waves")
    if not 0.0 < args.held_fraction <= 1.0:
        raise ValueError(f"--held-fraction must be in (0, 1], got {args.held_fraction}")
    if any(s > 10.0 for s in args.scales):
        raise ValueError("--scales must be in [0, 10]")
    if any(not 0.0 < v <= 8.0 for v in args.speeds):
        raise ValueError("--speeds must be in (0, 8] m/s")


def _held_by(rows: list[dict[str, str]], runs: list[Run]) -> dict[str, bool | None]:
    by = {r["run_id"]: r for r in rows}
    out: dict[str, bool | None] = {}
    for run in runs:
        r = by.get(run.run_id)
        out[run.run_id] = None if r is None or r["status"] != "ok" else r["held"] == "True"
    return out


def run_frontier(args: argparse.Namespace, cfg: ExplorerConfig | None = None) -> dict[str, Any]:
    """Run the frontier sweeps and return ``rows``, ``held_fraction``, ``speed_rows`` and the
    settings; writes the figure when ``args.plots`` is set."""
    _check(args)
    client, cluster = make_client(args.scheduler, args.workers)
    try:
        return _run_frontier(args, client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _run_frontier(args: argparse.Namespace, client) -> dict[str, Any]:
    seeds = list(range(1, args.seeds + 1))
    scales = sorted(set(args.scales))
    spec = SweepSpec(name="frontier", scenarios=list(args.tests), controllers=list(
        args.controllers), seeds=seeds)
    cfg_path = getattr(args, "config", None)
    thr = args.held_fraction
    alive = {(t, c, a) for t in args.tests for c in args.controllers for a in args.axes}
    frac: dict[tuple[str, str, str], dict[float, float | None]] = defaultdict(dict)
    failed_runs = 0
    for s in scales:
        runs, cell = [], {}
        for t, c, a in sorted(alive):
            sc = scale_tuple(s, a)
            for seed in seeds:
                run = Run(t, c, seed, sc["current"], sc["wind"], sc["waves"],
                          args.duration_s, ())
                runs.append(run)
                cell[run.run_id] = (t, c, a)
        if not runs:
            break
        summ = run_sweep(spec, args.out, cfg_path=cfg_path, scheduler=args.scheduler,
                         n_workers=args.workers, progress=not args.no_progress, runs=runs,
                         client=client)
        failed_runs += summ["failed"]
        held = _held_by(read_table(args.out), runs)
        count: dict[tuple, list[bool]] = defaultdict(list)
        for rid, h in held.items():
            if h is not None:
                count[cell[rid]].append(h)
        for key in sorted(alive):
            hs = count.get(key, [])
            f = (sum(hs) / len(hs)) if hs else None
            frac[key][s] = f
            if f is None or f < thr:
                alive.discard(key)
    rows = []
    for t in args.tests:
        for c in args.controllers:
            for a in args.axes:
                fr = frac.get((t, c, a), {})
                front = frontier_scale({s: fr.get(s) for s in scales}, thr)
                rows.append({"test": t, "controller": c, "axis": a, "frontier_scale": front,
                             "held_fraction": {f"{s:g}": fr.get(s) for s in scales}})
    speed_rows = _speed_frontier(args, cfg_path, seeds, thr, client) if args.speeds else []
    out = {"rows": rows, "speed_rows": speed_rows, "seeds": len(seeds), "scales": scales,
           "held_threshold": thr, "failed_runs": failed_runs, "runs_table": str(args.out)}
    _print(out)
    if args.plots:
        out["figure"] = plot_frontier(out, args.plots)
    return out


def _speed_frontier(args, cfg_path, seeds, thr, client) -> list[dict[str, Any]]:
    speeds = sorted(set(args.speeds))
    sc = scale_tuple(args.speed_scale, "all")
    spec = SweepSpec(name="frontier-speed", scenarios=["test2"],
                     controllers=list(args.controllers), seeds=seeds)
    alive = set(args.controllers)
    frac: dict[str, dict[float, float | None]] = defaultdict(dict)
    for v in speeds:
        runs, cell = [], {}
        for c in sorted(alive):
            for seed in seeds:
                run = Run("test2", c, seed, sc["current"], sc["wind"], sc["waves"],
                          args.duration_s, (("reference_speed_m_s", v),))
                runs.append(run)
                cell[run.run_id] = c
        if not runs:
            break
        run_sweep(spec, args.out, cfg_path=cfg_path, scheduler=args.scheduler,
                  n_workers=args.workers, progress=not args.no_progress, runs=runs,
                  client=client)
        held = _held_by(read_table(args.out), runs)
        count: dict[str, list[bool]] = defaultdict(list)
        for rid, h in held.items():
            if h is not None:
                count[cell[rid]].append(h)
        for c in sorted(alive):
            hs = count.get(c, [])
            f = (sum(hs) / len(hs)) if hs else None
            frac[c][v] = f
            if f is None or f < thr:
                alive.discard(c)
    rows = []
    for c in args.controllers:
        front = frontier_scale({v: frac[c].get(v) for v in speeds}, thr)
        rows.append({"test": "test2", "controller": c, "disturbance_scale": args.speed_scale,
                     "frontier_speed_m_s": front,
                     "held_fraction": {f"{v:g}": frac[c].get(v) for v in speeds}})
    return rows


def _fmt(f: float | None) -> str:
    return "  -  " if f is None else f"{f:5.2f}"


def _print(out: dict[str, Any]) -> None:
    print(f"frontier over {out['seeds']} seeds (held on >= {out['held_threshold']:.0%}); "
          "held fraction per scale ('-' = not run: lost at a lower scale)")
    scales = out["scales"]
    print(f"{'test':16s} {'controller':9s} {'axis':8s} {'frontier':>8s}  "
          + " ".join(f"{s:5g}" for s in scales))
    for r in out["rows"]:
        fs = "none" if r["frontier_scale"] is None else f"{r['frontier_scale']:g}"
        print(f"{r['test']:16s} {r['controller']:9s} {r['axis']:8s} {fs:>8s}  "
              + " ".join(_fmt(r["held_fraction"][f"{s:g}"]) for s in scales))
    for r in out["speed_rows"]:
        fs = "none" if r["frontier_speed_m_s"] is None else f"{r['frontier_speed_m_s']:g} m/s"
        print(f"test2 speed      {r['controller']:9s} scale {r['disturbance_scale']:g}: "
              f"frontier {fs}  " + " ".join(f"{k}:{_fmt(v)}"
                                             for k, v in r["held_fraction"].items()))


def plot_frontier(out: dict[str, Any], plots_dir: str | Path) -> str:
    """Held fraction against scale, one panel per test and axis, plus the speed frontier."""
    from sitl.extras import pyplot

    plt = pyplot()

    tests = sorted({r["test"] for r in out["rows"]})
    axes_names = sorted({r["axis"] for r in out["rows"]}, key=lambda a: (a != "all", a))
    ncol = len(axes_names) + (1 if out["speed_rows"] else 0)
    fig, axs = plt.subplots(len(tests), ncol, figsize=(3.2 * ncol, 2.6 * len(tests)),
                            squeeze=False, sharey=True)
    for i, t in enumerate(tests):
        for j, a in enumerate(axes_names):
            ax = axs[i][j]
            for r in out["rows"]:
                if r["test"] != t or r["axis"] != a:
                    continue
                xs = [float(k) for k, v in r["held_fraction"].items() if v is not None]
                ys = [v for v in r["held_fraction"].values() if v is not None]
                ax.plot(xs, ys, marker="o", label=r["controller"])
            ax.axhline(out["held_threshold"], color="grey", lw=0.8, ls="--")
            ax.set_title(f"{t}, {a}" + (" together" if a == "all" else " alone"), fontsize=9)
            ax.set_xlabel("disturbance scale")
            ax.set_ylim(-0.05, 1.05)
            # every panel on the same scale axis (a test lost at the first level has one point)
            ax.set_xlim(0.0, 1.05 * max(float(x) for x in out["scales"]))
            if j == 0:
                ax.set_ylabel("held fraction")
        if out["speed_rows"] and i == 0:
            ax = axs[0][-1]
            for r in out["speed_rows"]:
                xs = [float(k) for k, v in r["held_fraction"].items() if v is not None]
                ys = [v for v in r["held_fraction"].values() if v is not None]
                ax.plot(xs, ys, marker="s", label=r["controller"])
            ax.axhline(out["held_threshold"], color="grey", lw=0.8, ls="--")
            ax.set_title(f"test2 speed, scale {out['speed_rows'][0]['disturbance_scale']:g}",
                         fontsize=9)
            ax.set_xlabel("u_d (m/s)")
            speeds = [float(k) for r in out["speed_rows"] for k in r["held_fraction"]]
            ax.set_xlim(min(speeds) - 0.3, max(speeds) + 0.3)
        elif out["speed_rows"]:
            axs[i][-1].axis("off")
    axs[0][0].legend(fontsize=7)
    fig.tight_layout()
    p = Path(plots_dir)
    p.mkdir(parents=True, exist_ok=True)
    f = p / "frontier.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    return str(f)


def frontier_scale(held_fraction: dict[float, float | None], threshold: float) -> float | None:
    """Largest scale of the unbroken run of levels held on >= ``threshold`` from the lowest."""
    front = None
    for s in sorted(held_fraction):
        f = held_fraction[s]
        if f is None or (isinstance(f, float) and math.isnan(f)) or f < threshold:
            break
        front = s
    return front
