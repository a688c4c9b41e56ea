"""RDO-MPC on the EKF estimate against RDO-MPC on the truth, same scenarios and seeds
(docs/estimation.md): cost ratio, estimator errors and the observer's disturbance error.

    .venv/bin/python scripts/estimation_study.py [--seeds N] [--scenarios test1,test2]
        [--jobs J] [--json FILE] [--process-model kinetic|kinematic] [--estimate-current on|off]

--jobs J > 1 runs on a Dask LocalCluster of J workers on 127.0.0.1 (the `study` extra), as
`usv-sim study` does; --jobs 1 in this process.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from autopilot.config import load_config
from autopilot.vessel import HullParams
from sitl.control_cli import _run_jobs
from sitl.scenarios import observer_scores, run_scenario


def _one(job: tuple[str, int, str, dict]) -> dict:
    scenario, seed, estimator, override = job
    cfg = load_config()
    if override:
        cfg = cfg.model_copy(update={"estimator": cfg.estimator.model_copy(update=override)})
    r = run_scenario(cfg, scenario, "rdo-mpc", seed=seed, estimator=estimator)
    m = {k: r.metrics[k] for k in ("scenario", "seed", "cumulative_cost", "lost_track",
                                   "rms_cross_track_m", "wall_time_s")}
    m["estimator_kind"] = estimator
    m["observer"] = observer_scores(r.log, HullParams.from_config(cfg.vessel))
    if "estimator" in r.metrics:
        m["estimator"] = r.metrics["estimator"]
    return m


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--scenarios", default="test1,test2")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--process-model", choices=("kinetic", "kinematic"), default=None,
                    help="override estimator.process_model (default: the config's)")
    ap.add_argument("--estimate-current", choices=("on", "off"), default=None,
                    help="override estimator.estimate_current")
    args = ap.parse_args()
    override = {k: v for k, v in (("process_model", args.process_model),
                                   ("estimate_current", None if args.estimate_current is None
                                    else args.estimate_current == "on")) if v is not None}
    jobs = [(sc, s, e, override) for sc in args.scenarios.split(",")
            for s in range(1, args.seeds + 1) for e in ("truth", "ekf")]
    # in this process for --jobs 1, else on a Dask LocalCluster on 127.0.0.1 (as usv-sim study)
    runs = _run_jobs(jobs, args.jobs, "estimation study", fn=_one)
    rows = []
    for sc in args.scenarios.split(","):
        for s in range(1, args.seeds + 1):
            t = next(m for m in runs if m["scenario"] == sc and m["seed"] == s
                     and m["estimator_kind"] == "truth")
            e = next(m for m in runs if m["scenario"] == sc and m["seed"] == s
                     and m["estimator_kind"] == "ekf")
            row = {
                "scenario": sc, "seed": s, "cost_truth": t["cumulative_cost"],
                "cost_ekf": e["cumulative_cost"],
                "cost_ratio": e["cumulative_cost"] / t["cumulative_cost"],
                "lost_truth": t["lost_track"], "lost_ekf": e["lost_track"],
                "obs_rel_err_u_truth": t["observer"].get("rel_rms_error_u"),
                "obs_rel_err_u_ekf": e["observer"].get("rel_rms_error_u"),
                "obs_rel_err_r_truth": t["observer"].get("rel_rms_error_r"),
                "obs_rel_err_r_ekf": e["observer"].get("rel_rms_error_r"),
                **{k: e["estimator"][k] for k in ("rms_position_m", "rms_raw_gnss_position_m",
                                                  "rms_heading_rad", "rms_surge_m_s",
                                                  "rms_sway_m_s", "rms_yaw_rate_rad_s",
                                                  "rms_current_error_m_s",
                                                  "peak_position_error_m")},
                "rejected": e["estimator"]["rejected_measurements"]["total"],
                "filter_ms_median": e["estimator"]["filter_step_ms"]["median"],
            }
            rows.append(row)
            print(f"{sc} seed {s}: J truth {row['cost_truth']:.4g} ekf {row['cost_ekf']:.4g} "
                  f"ratio {row['cost_ratio']:.3f} (lost {row['lost_truth']}/{row['lost_ekf']}); "
                  f"rms pos {row['rms_position_m']:.2f} m (raw GNSS "
                  f"{row['rms_raw_gnss_position_m']:.2f}), ψ {row['rms_heading_rad']:.4f} rad, "
                  f"u {row['rms_surge_m_s']:.3f} v {row['rms_sway_m_s']:.3f} m/s, r "
                  f"{row['rms_yaw_rate_rad_s']:.4f} rad/s; observer rel. err u "
                  f"{row['obs_rel_err_u_truth']:.3f}→{row['obs_rel_err_u_ekf']:.3f}, r "
                  f"{row['obs_rel_err_r_truth']:.3f}→{row['obs_rel_err_r_ekf']:.3f}")
    for sc in args.scenarios.split(","):
        rs = [r["cost_ratio"] for r in rows if r["scenario"] == sc]
        print(f"{sc}: cost ratio ekf/truth median {np.median(rs):.3f}, max {np.max(rs):.3f} "
              f"over {len(rs)} seeds")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "runs": runs}, f, indent=2, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
