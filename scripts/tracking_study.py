"""Mission tracking on the product path over seeds, controllers and cruise speeds
(docs/guidance.md, "Measured (issue 10)").

    .venv/bin/python scripts/tracking_study.py [--seeds 1-10] [--controllers rdo-mpc,los-pid]
        [--cruise 2,3,4] [--calm | --no-waves] [--nav filter|truth] [--wave-preview]
        [--current filter|truth] [--controller-config FILE] [--guidance-config FILE]
        [--jobs J] [--json FILE]

Each run is `usv-demo --inprocess --controller C --cruise U --seed S` (the demonstration mission
in the default sea, ``--calm``, or ``--no-waves``: its current and wind alone): the gateway-free
lockstep twin of the main job, on the plant's clock, the controller on the navigation filter's
estimate (``--nav truth``: on the plant's true state, a diagnostic; ``--wave-preview``: the
RDO-MPC told the plant's true future wave loads, another). It prints, per controller
and cruise speed, the RMS cross-track error from the legs per seed, the median RMS and median
max, the worst max, the worst turn overshoot, the seeds whose RMS exceeds 15 m (the heading lost
at least once), the median RMS to the plan guidance made (rdo-mpc only), the median mission
time, the median RMS and max path error (the distance from the path around the boat,
``usv-demo``'s ``path_error``: the legs' cross-track has a floor of R sin(turn) at each waypoint
switch), and — at 3 m/s for the RDO-MPC — the issue's target (RMS ≤ 1.5 m and max ≤ 5 m), met on
how many seeds, by either measure. The runs are deterministic; --jobs J > 1 runs them on a Dask
LocalCluster of J workers on 127.0.0.1 (the `study` extra), as `usv-sim study` does; --jobs 1 in
this process.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path

# run as a file (python scripts/NAME.py): the checkout's root on the path, for its own packages
if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.config import ConfigError
from autopilot.main import add_mission_config_arguments
from autopilot.mission_mpc import load_mission_configs
from scripts.loiter_study import _fmt, parse_seeds, write_json
from sitl.control_cli import _run_jobs

TARGET_RMS_M, TARGET_MAX_M, TARGET_CRUISE_M_S = 1.5, 5.0, 3.0  # issue 10, the RDO-MPC at 3 m/s
LOST_RMS_M = 15.0  # an RMS above this means the heading was lost at least once
CONTROLLERS = ("rdo-mpc", "los-pid")
KEYS = ("waypoints_total", "waypoints_reached", "rms_cross_track_m", "max_cross_track_m",
        "rms_path_error_m", "max_path_error_m",
        "rms_cross_track_to_plan_m", "max_cross_track_to_plan_m", "worst_turn_overshoot_m",
        "sim_time_s", "controller", "mpc_prediction", "track_alarms")


def parse_speeds(text: str) -> list[float]:
    """"2,3,4" → [2.0, 3.0, 4.0] (each in (0, 6] m/s)."""
    try:
        speeds = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"cruise {text!r}: expected speeds in m/s like 2,3,4") from None
    if not speeds or not all(math.isfinite(u) and 0.0 < u <= 6.0 for u in speeds):
        raise ValueError(f"cruise {text!r}: need at least one speed, each in (0, 6] m/s")
    return speeds


def one_run(job: tuple) -> dict:
    """One mission on the product path; the summary of `usv-demo --inprocess --json`.
    ``job`` is (controller, cruise_m_s, seed, calm, nav, no_waves, wave_preview, current,
    controller_config, guidance_config)."""
    from sitl.usv_demo import run_inprocess

    (controller, cruise, seed, calm, nav, no_waves, wave_preview, current, ccfg,
     gcfg) = job
    with tempfile.TemporaryDirectory(prefix="tracking-study-") as d:
        summary, ok = run_inprocess(Path(d) / "run", controller=controller, cruise_m_s=cruise,
                                    seed=seed, calm=calm, no_waves=no_waves, nav=nav,
                                    wave_preview=wave_preview, current=current,
                                    controller_config=None if ccfg is None else Path(ccfg),
                                    guidance_config=None if gcfg is None else Path(gcfg),
                                    log=lambda _m: None)
    return {"controller_asked": controller, "cruise_m_s": cruise, "seed": seed,
            "completed": bool(ok), **{k: summary.get(k) for k in KEYS}}


def summarise(runs: list[dict], controllers: list[str], speeds: list[float]) -> list[dict]:
    """Per controller and cruise speed: the seeds' figures, medians, worst cases, the target."""
    out = []
    for c in controllers:
        for u in speeds:
            rows = [r for r in runs if r["controller_asked"] == c and r["cruise_m_s"] == u]
            if not rows:
                continue
            rms = [r["rms_cross_track_m"] for r in rows]
            mx = [r["max_cross_track_m"] for r in rows]
            plan = [r["rms_cross_track_to_plan_m"] for r in rows
                    if r.get("rms_cross_track_to_plan_m") is not None]
            over = [r["worst_turn_overshoot_m"] for r in rows
                    if r.get("worst_turn_overshoot_m") is not None]
            prms = [r["rms_path_error_m"] for r in rows if r.get("rms_path_error_m") is not None]
            pmax = [r["max_path_error_m"] for r in rows if r.get("max_path_error_m") is not None]
            paths = len(prms) == len(rows) and len(pmax) == len(rows)
            recorded = all(r.get("track_alarms") is not None for r in rows)
            row = {
                "controller": c, "cruise_m_s": u, "seeds": [r["seed"] for r in rows],
                "rms_m": rms, "max_m": mx,
                "median_rms_m": statistics.median(rms), "median_max_m": statistics.median(mx),
                "path_rms_m": prms if paths else None, "path_max_m": pmax if paths else None,
                "median_path_rms_m": statistics.median(prms) if paths else None,
                "median_path_max_m": statistics.median(pmax) if paths else None,
                "worst_max_m": max(mx), "lost": sum(v > LOST_RMS_M for v in rms),
                "worst_turn_overshoot_m": max(over) if over else None,
                "median_rms_to_plan_m": statistics.median(plan) if plan else None,
                "median_sim_time_s": statistics.median(r["sim_time_s"] for r in rows),
                "completed": sum(r["completed"] for r in rows),
                # the off-track alarm (vehicle.failsafe.track_limit_m): how many sounded, on
                # how many runs (None: the runs did not record it)
                "track_alarms": sum(r["track_alarms"] for r in rows) if recorded else None,
                "runs_with_track_alarms": (sum(r["track_alarms"] > 0 for r in rows)
                                           if recorded else None),
                "target_met": None, "target_met_path": None,
            }
            if c == "rdo-mpc" and u == TARGET_CRUISE_M_S:
                row["target_met"] = sum(a <= TARGET_RMS_M and b <= TARGET_MAX_M
                                        for a, b in zip(rms, mx, strict=True))
                if paths:
                    row["target_met_path"] = sum(a <= TARGET_RMS_M and b <= TARGET_MAX_M
                                                 for a, b in zip(prms, pmax, strict=True))
            out.append(row)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-10", help="a range like 1-10 or a list like 1,3,5")
    ap.add_argument("--controllers", default="rdo-mpc,los-pid",
                    help=f"comma-separated, of {', '.join(CONTROLLERS)} (default both)")
    ap.add_argument("--cruise", default="2,3,4", help="cruise speeds in m/s (default 2,3,4)")
    sea = ap.add_mutually_exclusive_group()
    sea.add_argument("--calm", action="store_true", help="no current, wind or waves")
    sea.add_argument("--no-waves", action="store_true",
                     help="the default current and wind without the waves")
    ap.add_argument("--nav", choices=("filter", "truth"), default="filter",
                    help="the controller on the filter's estimate (the product) or the truth")
    ap.add_argument("--wave-preview", action="store_true",
                    help="a diagnostic: the RDO-MPC told the plant's true future wave loads "
                         "(usv-demo --inprocess --wave-preview); rdo-mpc only")
    ap.add_argument("--current", choices=("filter", "truth"), default="filter",
                    help="the water current in the controller's estimate: the filter's (the "
                         "product; none) or, a diagnostic, the plant's (usv-demo --current)")
    add_mission_config_arguments(ap)  # the autopilot's own, passed on to each run
    ap.add_argument("--jobs", type=int, default=2, help="Dask workers (1: in this process)")
    ap.add_argument("--json", default=None, help="write the runs and the summary here")
    a = ap.parse_args(argv)
    try:
        seeds = parse_seeds(a.seeds)
        speeds = parse_speeds(a.cruise)
        controllers = [c.strip() for c in a.controllers.split(",") if c.strip()]
        bad = [c for c in controllers if c not in CONTROLLERS]
        if not controllers or bad:
            raise ValueError(f"--controllers {a.controllers!r}: give one or more of "
                             f"{', '.join(CONTROLLERS)}")
        if a.jobs < 1:
            raise ValueError(f"--jobs must be >= 1, got {a.jobs}")
        if a.wave_preview and controllers != ["rdo-mpc"]:
            raise ValueError("--wave-preview needs --controllers rdo-mpc (it is the MPC's)")
        try:  # before any run starts
            load_mission_configs(a.controller_config, a.guidance_config)
        except ConfigError as exc:
            raise ValueError(str(exc)) from None
    except ValueError as exc:
        print(f"tracking_study: {exc}", file=sys.stderr)
        return 2
    paths = [None if p is None else str(p.resolve())
             for p in (a.controller_config, a.guidance_config)]
    jobs = [(c, u, s, a.calm, a.nav, a.no_waves, a.wave_preview, a.current, *paths)
            for c in controllers for u in speeds for s in seeds]
    runs = _run_jobs(jobs, a.jobs, "tracking study", fn=one_run)
    table = summarise(runs, controllers, speeds)
    for row in table:
        per_seed = " ".join(f"{v:.2f}" for v in row["rms_m"])
        line = (f"{row['controller']:>8} {row['cruise_m_s']:g} m/s: RMS {per_seed} | median "
                f"{row['median_rms_m']:.2f} / max {row['median_max_m']:.2f} m, worst max "
                f"{row['worst_max_m']:.2f} m, lost {row['lost']}/{len(row['rms_m'])}, worst "
                f"overshoot {_fmt(row['worst_turn_overshoot_m'])} m, to plan "
                f"{_fmt(row['median_rms_to_plan_m'])} m, time {row['median_sim_time_s']:.0f} s, "
                f"completed {row['completed']}/{len(row['rms_m'])}")
        if row["track_alarms"] is not None:
            line += (f", off-track alarms {row['track_alarms']} on "
                     f"{row['runs_with_track_alarms']}/{len(row['rms_m'])} runs")
        if row["median_path_rms_m"] is not None:
            line += (f"; path error median {row['median_path_rms_m']:.2f} / max "
                     f"{row['median_path_max_m']:.2f} m, worst max {max(row['path_max_m']):.2f} m")
        if row["target_met"] is not None:
            line += (f"; target (RMS <= {TARGET_RMS_M:g} m, max <= {TARGET_MAX_M:g} m) met on "
                     f"{row['target_met']}/{len(row['rms_m'])} from the legs")
            if row["target_met_path"] is not None:
                line += f", {row['target_met_path']}/{len(row['rms_m'])} from the path"
        print(line)
    if a.json:
        write_json(a.json, {"calm": a.calm, "no_waves": a.no_waves, "nav": a.nav,
                            "wave_preview": a.wave_preview, "current": a.current,
                            "controller_config": paths[0], "guidance_config": paths[1],
                            "runs": runs,
                            "summary": table})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
