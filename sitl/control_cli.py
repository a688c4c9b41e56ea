"""``usv-sim run | table4 | sensitivity | bench``: the Section 4 studies from the command line.

    usv-sim run SCENARIO --controller NAME [--as-printed] [--seed N] [--rho-zeta X]
                [--no-waves] [--calm] [--estimator {truth,ekf}] [--json FILE] [--plots DIR]
    usv-sim table4 [--as-printed] [--seeds N] [--no-waves] [--jobs J] [--json FILE]
    usv-sim sensitivity [--seeds N] [--json FILE]
    usv-sim bench [--steps N] [--json FILE] [--controller-config FILE]
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import math
import os
import sys
from pathlib import Path

import numpy as np

from autopilot.config import ExplorerConfig
from autopilot.control.params import ControllerConfig, load_controller_config
from autopilot.flight_log import FlightLogError, FlightLogWriter
from autopilot.vessel import HullParams
from sitl.extras import tqdm
from sitl.scenarios import (
    CONTROLLERS,
    ESTIMATORS,
    SCENARIOS,
    STARTS,
    RunResult,
    observer_scores,
    run_scenario,
)
from sitl.study_plots import figures_beside, path_of

PAPER_TABLE4 = {  # Section 4, Table 4: cumulative Σ J_k
    1: {"mpc": 781_050.0, "asmc": 771_000.0, "rdo-mpc": 753_200.0},
    2: {"mpc": 830_250.0, "asmc": 831_450.0, "rdo-mpc": 739_250.0},
}
TABLE4_CONTROLLERS = ("mpc", "mpc-wf", "asmc", "rdo-mpc", "los-pid")
RHO_SWEEP = (0.0, 1.0, 10.0, 100.0)
log = logging.getLogger(__name__)


def _write_json(path: str | None, data: dict) -> None:
    if path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(p.suffix + ".tmp")
        tmp.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")
        os.replace(tmp, p)
        log.info("wrote %s", p)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None
    if not 0 <= v < 2**32:
        raise argparse.ArgumentTypeError(f"seed must be in [0, 2^32), got {v}")
    return v


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def _controller_config(args: argparse.Namespace) -> ControllerConfig | None:
    """``--controller-config FILE`` loaded and validated (``None``: the shipped default).

    A bad file raises :class:`~autopilot.config.ConfigError` naming the file and the key;
    ``usv-sim`` turns it into exit status 2."""
    path = getattr(args, "controller_config", None)
    return load_controller_config(path) if path else None


def _add_controller_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller-config", metavar="FILE", default=None,
                   help="your own controller parameters (a copy of the shipped "
                        "controller.yaml; `usv-sim show-config controller` prints it)")


# --------------------------------------------------------------------------- run
def _cmd_run(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    flight_log = None
    if args.flight_log:
        try:
            flight_log = FlightLogWriter(args.flight_log, meta={
                "scenario": args.scenario, "controller": args.controller, "seed": args.seed,
                "estimator": args.estimator,
                "as_printed": args.as_printed, "waves": not args.no_waves,
                "environment": not args.calm})
        except FlightLogError as exc:
            print(f"usv-sim run: error: {exc}", file=sys.stderr)
            return 2
    try:
        res = run_scenario(
            cfg,
            args.scenario,
            args.controller,
            seed=args.seed,
            as_printed=args.as_printed,
            rho_zeta=args.rho_zeta,
            waves=not args.no_waves,
            environment=not args.calm,
            estimator=args.estimator,
            controller_cfg=_controller_config(args),
            flight_log=flight_log,
            governor=False if args.no_governor else None,
            start=args.start,
        )
    finally:
        if flight_log is not None:
            flight_log.close()
    out = dict(res.metrics)
    if args.controller == "rdo-mpc":
        out["observer"] = observer_scores(res.log, HullParams.from_config(cfg.vessel))
    _print_run(out)
    if "estimator" in out:
        e = out["estimator"]
        print(f"estimator ekf: rms position {e['rms_position_m']:.2f} m (peak "
              f"{e['peak_position_error_m']:.2f} m), rms heading {e['rms_heading_rad']:.4f} rad, "
              f"rms surge {e['rms_surge_m_s']:.3f} m/s, rejected "
              f"{e['rejected_measurements']['total']}, filter step median "
              f"{e['filter_step_ms']['median']:.2f} ms")
    _write_json(args.json, out)
    if args.plots:
        from sitl.plots import plot_run

        for p in plot_run(res, cfg, Path(args.plots)):
            log.info("wrote %s", p)
        if res.log.est_state:
            from sitl.plots_estimation import plot_estimate

            for p in plot_estimate(res, Path(args.plots)):
                log.info("wrote %s", p)
    return 0


def _print_run(m: dict) -> None:
    print(
        f"{m['scenario']} {m['controller']}{' (as printed)' if m['as_printed'] else ''} "
        f"seed {m['seed']}: cumulative_cost {m['cumulative_cost']:.4g} "
        f"(error term {m['error_cost']:.4g}), rms cross-track {m['rms_cross_track_m']:.2f} m, "
        f"max {m['max_abs_cross_track_m']:.2f} m, lost_track {m['lost_track']}, "
        f"governor {'on' if m.get('governor') else 'off'}, "
        f"violations {m['actuator_violations']}, step median {m['step_time_ms']['median']:.3f} ms"
    )


# --------------------------------------------------------------------------- table 4
def _one(job: tuple) -> dict:
    cfg, scenario, controller, seed, as_printed, waves, rho, cc = job
    r = run_scenario(
        cfg, scenario, controller, seed=seed, as_printed=as_printed, waves=waves, rho_zeta=rho,
        controller_cfg=cc,
    )
    m = dict(r.metrics)
    if controller == "rdo-mpc":
        m["observer"] = observer_scores(r.log, HullParams.from_config(cfg.vessel))
    m["path_ned"] = path_of(r)  # for the figures; not written to the JSON
    return m


def _run_jobs(jobs: list[tuple], n_jobs: int, label: str, fn=None) -> list[dict]:
    """Run ``fn(job)`` (default: one scenario) for every job, in order, with a progress bar on
    a tty: in this process for ``n_jobs`` = 1, else on a Dask LocalCluster of ``n_jobs``
    workers on 127.0.0.1 (sitl/sweep.py, ``make_client``; the ``study`` extra), the engine the
    sweeps use. Results come back in the order of ``jobs``."""
    fn = fn or _one

    show = sys.stderr.isatty()
    if n_jobs <= 1:
        return [fn(j) for j in tqdm(jobs, desc=label, disable=not show)]
    from sitl.extras import require
    from sitl.sweep import make_client

    dd = require("dask.distributed", "--jobs > 1 (runs on Dask)", extra="study")
    client, cluster = make_client(None, n_jobs)
    try:
        futures = client.map(fn, jobs, pure=False)
        for _ in tqdm(dd.as_completed(futures), total=len(futures), desc=label,
                      disable=not show):
            pass
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def table4_rows(results: list[dict], seeds: int) -> list[dict]:
    rows = []
    for test, scen in ((1, "test1"), (2, "test2")):
        for ctrl in TABLE4_CONTROLLERS:
            rs = [m for m in results if m["scenario"] == scen and m["controller"] == ctrl]
            costs = np.array([m["cumulative_cost"] for m in rs])
            rows.append(
                {
                    "test": test,
                    "controller": ctrl,
                    "cumulative_cost": float(np.median(costs)),
                    "error_cost": float(np.median([m["error_cost"] for m in rs])),
                    "worst_seed_cost": float(np.max(costs)),
                    "worst_seed": int(rs[int(np.argmax(costs))]["seed"]),
                    "lost_tracks": int(sum(m["lost_track"] for m in rs)),
                    "violations": int(
                        sum(
                            m["actuator_violations"]["magnitude"] + m["actuator_violations"]["rate"]
                            for m in rs
                        )
                    ),
                    "seeds": seeds,
                    "paper_cost": PAPER_TABLE4[test].get(ctrl),
                }
            )
    # relative gain of RDO-MPC against each baseline: median over the seeds where neither run
    # lost the track (a lost run is a failure, not a number), and the worst of those seeds
    for test, scen in ((1, "test1"), (2, "test2")):
        ours = {m["seed"]: m for m in results
                if m["scenario"] == scen and m["controller"] == "rdo-mpc"}
        for row in rows:
            if row["test"] != test or row["controller"] == "rdo-mpc":
                continue
            base = {m["seed"]: m for m in results
                    if m["scenario"] == scen and m["controller"] == row["controller"]}
            both = [s for s in ours if s in base
                    and not ours[s]["lost_track"] and not base[s]["lost_track"]]
            gains = [100.0 * (base[s]["cumulative_cost"] - ours[s]["cumulative_cost"])
                     / base[s]["cumulative_cost"] for s in both]
            row["gain_seeds"] = len(both)
            row["rdo_mpc_gain_pct_median"] = float(np.median(gains)) if gains else None
            row["rdo_mpc_gain_pct_worst"] = float(np.min(gains)) if gains else None
    return rows


def _print_table4(rows: list[dict], as_printed: bool, waves: bool) -> None:
    print(f"Table 4 ({'as printed' if as_printed else 'ours'}, waves {'on' if waves else 'off'}):"
          " median cumulative cost Σ J_k over seeds")
    print(f"{'test':>4} {'controller':<9} {'median J':>11} {'worst J':>11} {'lost':>4} "
          f"{'viol':>5} {'RDO gain med/worst % (seeds)':>25} {'paper J':>9}")
    for r in rows:
        if r.get("rdo_mpc_gain_pct_median") is not None:
            gain = (f"{r['rdo_mpc_gain_pct_median']:+6.1f} / {r['rdo_mpc_gain_pct_worst']:+6.1f}"
                    f" ({r['gain_seeds']})")
        elif "gain_seeds" in r:
            gain = "n/a (lost tracks)"
        else:
            gain = ""
        paper = f"{r['paper_cost']:.0f}" if r["paper_cost"] else "-"
        print(f"{r['test']:>4} {r['controller']:<9} {r['cumulative_cost']:>11.4g} "
              f"{r['worst_seed_cost']:>11.4g} {r['lost_tracks']:>4} {r['violations']:>5} "
              f"{gain:>25} {paper:>9}")
    print("paper's gains of RDO-MPC: Test 1 3.57 % vs MPC, 2.31 % vs ASMC; "
          "Test 2 10.96 % vs MPC, 11.09 % vs ASMC")


def _cmd_table4(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    waves = not args.no_waves
    jobs = [
        (cfg, scen, ctrl, seed, args.as_printed and ctrl in ("mpc", "rdo-mpc"), waves, None,
         _controller_config(args))
        for scen in ("test1", "test2")
        for ctrl in TABLE4_CONTROLLERS
        for seed in range(1, args.seeds + 1)
    ]
    results = _run_jobs(jobs, args.jobs, "table4")
    rows = table4_rows(results, args.seeds)
    _print_table4(rows, args.as_printed, waves)
    paths = [m.pop("path_ned", None) for m in results]
    _write_json(args.json, {"as_printed": args.as_printed, "waves": waves, "rows": rows,
                            "runs": results})
    if args.json:
        figures_beside(args.json, results, paths)
    return 0


# --------------------------------------------------------------------------- sensitivity
def _cmd_sensitivity(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    jobs = [
        (cfg, args.scenario, "rdo-mpc", seed, False, True, rho, _controller_config(args))
        for rho in RHO_SWEEP
        for seed in range(1, args.seeds + 1)
    ]
    results = _run_jobs(jobs, args.jobs, "sensitivity")
    rows = []
    print(f"Section 4.3: {args.scenario}, RDO-MPC, slack usage and tracking error per ρ_ζ "
          "(median over seeds)")
    print(f"{'rho':>6} {'mean ζ':>9} {'max ζ':>7} {'rms y_e m':>10} {'J':>11} {'lost':>4}")
    for rho in RHO_SWEEP:
        rs = [m for m in results if m.get("rho_zeta") == rho]
        row = {
            "rho_zeta": rho,
            "mean_slack": float(np.median([m["qp"]["mean_slack"] for m in rs])),
            "max_slack": float(np.median([m["qp"]["max_slack"] for m in rs])),
            "rms_cross_track_m": float(np.median([m["rms_cross_track_m"] for m in rs])),
            "rms_heading_error_rad": float(np.median([m["rms_heading_error_rad"] for m in rs])),
            "cumulative_cost": float(np.median([m["cumulative_cost"] for m in rs])),
            "lost_tracks": int(sum(m["lost_track"] for m in rs)),
        }
        rows.append(row)
        print(f"{rho:>6g} {row['mean_slack']:>9.4f} {row['max_slack']:>7.3f} "
              f"{row['rms_cross_track_m']:>10.2f} {row['cumulative_cost']:>11.4g} "
              f"{row['lost_tracks']:>4}")
    mono = all(a["mean_slack"] >= b["mean_slack"] for a, b in itertools.pairwise(rows))
    print(f"slack usage falls monotonically with ρ_ζ: {mono}")
    paths = [m.pop("path_ned", None) for m in results]
    _write_json(args.json, {"scenario": args.scenario, "rows": rows, "monotone": mono,
                            "runs": results})
    if args.json:
        figures_beside(args.json, results, paths)
    return 0


# --------------------------------------------------------------------------- bench
def _cmd_bench(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    out: dict = {"controllers": {}, "realtime_factor": {"test1": {}}}
    qp_ms: list[float] = []
    ccfg = _controller_config(args)
    for ctrl in CONTROLLERS:
        res: RunResult = run_scenario(cfg, "test1", ctrl, seed=1, controller_cfg=ccfg)
        st = res.log.status
        steps = np.asarray(res.log.step_ms)
        entry = {"step_ms": _stats(steps), "steps": int(steps.size)}
        for part in ("qp_solve_ms", "refine_ms", "build_ms", "observer_ms"):
            vals = [s[part] for s in st if part in s]
            if vals:
                entry[part.removesuffix("_ms") + "_ms"] = _stats(np.asarray(vals))
        if any("step_ms" in s for s in st):
            ctrl_only = np.asarray([s["step_ms"] for s in st if "step_ms" in s])
            entry["controller_ms"] = _stats(ctrl_only)
            entry["allocation_ms"] = _stats(steps[: ctrl_only.size] - ctrl_only)
        if ctrl in ("rdo-mpc", "mpc"):
            qp_ms += [s["qp_solve_ms"] for s in st if "qp_solve_ms" in s]
        out["controllers"][ctrl] = entry
        out["realtime_factor"]["test1"][ctrl] = res.metrics["realtime_factor"]
        print(f"{ctrl:<8} step median {entry['step_ms']['median']:.3f} ms, "
              f"p99 {entry['step_ms']['p99']:.3f} ms over {entry['steps']} steps; "
              f"Test 1 closed loop {res.metrics['realtime_factor']:.0f}x real time"
              + ("  (lost track: run ended early)" if res.metrics["lost_track"] else ""))
    res = run_scenario(cfg, "test1", "rdo-mpc", seed=1, estimator="ekf", controller_cfg=ccfg)
    out["navigation_filter_ms"] = res.metrics["estimator"]["filter_step_ms"]
    print(f"navigation filter (EKF, sensors → estimate, per 0.1 s period, Test 1 rdo-mpc): "
          f"median {out['navigation_filter_ms']['median']:.3f} ms, "
          f"p99 {out['navigation_filter_ms']['p99']:.3f} ms")
    # both process models on one recorded input stream (60 s of the same run), CPU time
    from sitl.filter_bench import compare, process_model_variants, record_stream

    events = record_stream(cfg, "test1", "rdo-mpc", seed=1, duration_s=60.0)
    cmp_ = compare(process_model_variants(cfg), events, repeats=3)
    ratio = cmp_["kinetic"]["median_ms"] / cmp_["kinematic"]["median_ms"]
    out["navigation_filter_replay_cpu_ms"] = {**cmp_, "kinetic_over_kinematic": ratio}
    print(f"navigation filter replay (60 s of Test 1, CPU ms per period, median of 3): "
          f"kinematic {cmp_['kinematic']['median_ms']:.3f}, kinetic "
          f"{cmp_['kinetic']['median_ms']:.3f} (ratio {ratio:.2f})")
    # the QP solver's own time (qp_solver in config/controller.yaml: DAQP for ours)
    out["qp_solve_ms"] = _stats(np.asarray(qp_ms)) if qp_ms else {}
    if qp_ms:
        print(f"QP solve alone (rdo-mpc, mpc): median {out['qp_solve_ms']['median']:.3f} ms, "
              f"p99 {out['qp_solve_ms']['p99']:.3f} ms")
    _write_json(args.json, out)
    return 0


def _stats(a: np.ndarray) -> dict:
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(np.max(a))}


# --------------------------------------------------------------------------- registry
def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="one Section 4 scenario, closed loop")
    p.add_argument("scenario", choices=tuple(SCENARIOS))
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument("--as-printed", action="store_true",
                   help="the paper's parameters for rdo-mpc and mpc (config/controller.yaml)")
    p.add_argument("--seed", type=_seed, default=1)
    p.add_argument("--rho-zeta", type=_nonneg_float, default=None, help="override ρ_ζ")
    p.add_argument("--no-waves", action="store_true", help="current and wind only")
    p.add_argument("--calm", action="store_true", help="no environment at all")
    p.add_argument("--start", choices=STARTS, default="paper",
                   help="paper: X(0) of Section 4, at rest (default); on-reference: on the "
                        "reference, moving with the water at its speed, the drives at the "
                        "thrust for it (a diagnostic)")
    p.add_argument("--no-governor", action="store_true",
                   help="give the controller the paper's reference as it stands, without the "
                        "feasible catch-up of config/controller.yaml `governor` "
                        "(docs/controller.md)")
    p.add_argument("--estimator", choices=ESTIMATORS, default="truth",
                   help="what the controller runs on: the true state (default, the paper's "
                        "tables) or the EKF on the simulated sensors (docs/estimation.md)")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--plots", metavar="DIR")
    p.add_argument("--flight-log", metavar="FILE",
                   help="write the per-tick flight log (a new file; read it with plot-log)")
    _add_controller_config(p)
    p.set_defaults(handler=_cmd_run)

    p = sub.add_parser("table4", help="Tests 1 and 2 for every controller over seeds")
    p.add_argument("--as-printed", action="store_true")
    p.add_argument("--seeds", type=_positive_int, default=5)
    p.add_argument("--no-waves", action="store_true")
    p.add_argument("--jobs", type=_positive_int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--json", metavar="FILE")
    _add_controller_config(p)
    p.set_defaults(handler=_cmd_table4)

    p = sub.add_parser("sensitivity", help="Section 4.3: ρ_ζ sweep (Test 3 by default)")
    p.add_argument("--scenario", choices=tuple(SCENARIOS), default="test3")
    p.add_argument("--seeds", type=_positive_int, default=3)
    p.add_argument("--jobs", type=_positive_int, default=min(2, os.cpu_count() or 1))
    p.add_argument("--json", metavar="FILE")
    _add_controller_config(p)
    p.set_defaults(handler=_cmd_sensitivity)

    p = sub.add_parser("bench", help="per-step cost of each controller and real-time factor")
    p.add_argument("--json", metavar="FILE")
    _add_controller_config(p)
    p.set_defaults(handler=_cmd_bench)
