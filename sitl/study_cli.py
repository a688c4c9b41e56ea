"""``usv-sim study`` and ``usv-sim ablation``: the comparisons behind docs/controller.md.

    usv-sim study [--seeds N] [--jobs J] [--controllers a,b] [--scenarios s,t] [--json FILE]
    usv-sim ablation [--seeds N] [--jobs J] [--json FILE]

``study``: every scenario × controller × seed, waves on and off, as printed and ours; one line
per (scenario, controller, variant, waves): median cumulative cost over seeds, the worst seed,
lost tracks and actuator violations. ``ablation``: RDO-MPC from the paper's parameters (as
printed) to ours, one change at a time (each row applies one more change of the ``ours`` set),
on Test 1, Test 1 with waves off and Test 2 in calm water. With ``--json FILE`` both write every
run's metrics, and figures beside the JSON (:mod:`sitl.study_plots`). Progress bars on a
terminal (tqdm).
"""

from __future__ import annotations

import argparse
import json
import logging

import numpy as np

from autopilot.config import ExplorerConfig
from autopilot.control.params import ControllerConfig, load_controller_config
from sitl.control_cli import (
    _add_controller_config,
    _controller_config,
    _positive_int,
    _run_jobs,
    _write_json,
)
from sitl.scenarios import CONTROLLERS, SCENARIOS, run_scenario
from sitl.study_plots import figures_beside

log = logging.getLogger(__name__)

STUDY_CONTROLLERS = ("mpc", "mpc-wf", "rdo-mpc", "asmc", "los-pid")


def _names(text: str, allowed: tuple[str, ...], what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in allowed]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"unknown {what} {', '.join(map(repr, bad)) or '(none given)'}; choose from "
            f"{', '.join(allowed)} (comma-separated)")
    return names


# --------------------------------------------------------------------------- study
def _cmd_study(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    ctrls, scens = args.controllers, args.scenarios
    cc = _controller_config(args)
    jobs = []
    for scen in scens:
        for ctrl in ctrls:
            for printed in ((False, True) if ctrl in ("mpc", "rdo-mpc") else (False,)):
                for waves in (True, False):
                    for seed in range(1, args.seeds + 1):
                        jobs.append((cfg, scen, ctrl, seed, printed, waves, None, cc))
    runs = _run_jobs(jobs, args.jobs, "study")
    print(f"{'scenario':<16}{'controller':<10}{'set':<11}{'waves':<6}{'median J':>11}"
          f"{'worst J':>11}{'err term':>11}{'lost':>6}{'viol':>6}")
    keys = sorted({(m["scenario"], m["controller"], m["as_printed"], m["waves"]) for m in runs},
                  key=lambda k: (list(SCENARIOS).index(k[0]), ctrls.index(k[1]), k[2], not k[3]))
    for k in keys:
        rs = [m for m in runs if (m["scenario"], m["controller"], m["as_printed"], m["waves"]) == k]
        c = np.array([m["cumulative_cost"] for m in rs])
        lost = sum(m["lost_track"] for m in rs)
        viol = sum(m["actuator_violations"]["magnitude"] + m["actuator_violations"]["rate"]
                   for m in rs)
        print(f"{k[0]:<16}{k[1]:<10}{'as printed' if k[2] else 'ours':<11}"
              f"{'on' if k[3] else 'off':<6}{np.median(c):>11.4g}{c.max():>11.4g}"
              f"{np.median([m['error_cost'] for m in rs]):>11.4g}{lost:>4}/{len(rs)}{viol:>6}")
    if args.json:
        paths = [m.pop("path_ned", None) for m in runs]
        for m in runs:
            m.pop("wall_time_s", None)
        _write_json(args.json, {"runs": runs})
        figures_beside(args.json, runs, paths)
    return 0


MPC_STEPS = [
    ("scaled QP variables, OSQP eps 1e-4 + exact active-set refinement",
     ["scale_variables", "osqp_eps_abs", "osqp_eps_rel", "osqp_max_iter", "osqp_polishing",
      "active_set_refinement", "osqp_retry_eps"]),
    ("N_p = 60 and ramp move blocks", ["horizon_np", "move_blocks"]),
    ("LQR terminal cost (3 Riccati steps)", ["riccati_iterations"]),
    ("yaw-rate error weight", ["q_r_error"]),
]
OBSERVER_STEP = ("observer: normalised inputs, gains, 5 s low-pass", None)
COMPOSITE_STEP = ("composite: shifted bounds, rate-aware, compensation limits, projection",
                  None)
GOVERNOR_STEP = ("feasible catch-up (reference governor)", None)
CATCH_UP_R_STEP = ("R on Δτ_r {r} during the catch-up = ours", None)  # {r}: ours' value
CASES = [
    ("test1", dict()),
    ("test1", dict(waves=False)),
    ("test2", dict(environment=False)),
    ("test2", dict(waves=False)),
]


def configurations(cc: ControllerConfig) -> list[tuple[str, ControllerConfig]]:
    """Progressive sets: row i = as_printed with the first i changes of ours applied."""
    cur = cc.as_printed
    rows = [("as printed", cc)]
    ours = cc.ours
    for label, keys in MPC_STEPS:
        upd = {k: getattr(ours.mpc, k) for k in keys}
        if "horizon_np" in keys:  # the blocks need the matching N_c
            upd["move_blocks"] = ours.mpc.move_blocks
        cur = cur.model_copy(update=dict(mpc=cur.mpc.model_copy(update=upd)))
        rows.append((label, cc.model_copy(update=dict(as_printed=cur))))
    cur = cur.model_copy(update=dict(observer=ours.observer))
    rows.append((OBSERVER_STEP[0], cc.model_copy(update=dict(as_printed=cur))))
    cur = cur.model_copy(update=dict(
        composite=ours.composite,
        mpc=ours.mpc.model_copy(update=dict(r_tau_r_catch_up=cc.as_printed.mpc.r_tau_r_catch_up))))
    rows.append((COMPOSITE_STEP[0], cc.model_copy(update=dict(as_printed=cur))))
    cur = cur.model_copy(update=dict(governor=ours.governor))
    rows.append((GOVERNOR_STEP[0], cc.model_copy(update=dict(as_printed=cur))))
    cur = cur.model_copy(update=dict(mpc=ours.mpc))
    label = CATCH_UP_R_STEP[0].format(r=f"{ours.mpc.r_tau_r_catch_up:g}"
                                      if ours.mpc.r_tau_r_catch_up is not None else "unchanged")
    rows.append((label, cc.model_copy(update=dict(as_printed=cur))))
    return rows


def _ablation_job(job: tuple) -> dict:
    cfg, row, label, ccfg, scen, kw, seed = job
    r = run_scenario(cfg, scen, "rdo-mpc", seed=seed, as_printed=True,
                     controller_cfg=ccfg, **kw)
    m = r.metrics
    return dict(row=row, label=label, scenario=scen, case=json.dumps(kw), seed=seed,
                cost=m["cumulative_cost"], error_cost=m["error_cost"], lost=m["lost_track"],
                violations=m["actuator_violations"]["magnitude"]
                + m["actuator_violations"]["rate"])


def _cmd_ablation(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    cc = _controller_config(args) or load_controller_config()
    confs = configurations(cc)
    jobs = [(cfg, i, lab, c, scen, kw, seed) for i, (lab, c) in enumerate(confs)
            for scen, kw in CASES for seed in range(1, args.seeds + 1)]
    res = _run_jobs(jobs, args.jobs, "ablation", fn=_ablation_job)
    print(f"{'#':>2} {'change (cumulative)':<72} " + " ".join(
        f"{s + ' ' + (k or ''):>26}" for s, k in
        [(s, ",".join(f"{x}={y}" for x, y in kw.items())) for s, kw in CASES]))
    table = []
    for i, (lab, _) in enumerate(confs):
        cells = []
        for scen, kw in CASES:
            rs = [r for r in res if r["row"] == i and r["scenario"] == scen
                  and r["case"] == json.dumps(kw)]
            med = float(np.median([r["cost"] for r in rs]))
            lost = sum(r["lost"] for r in rs)
            viol = sum(r["violations"] for r in rs)
            cells.append(dict(scenario=scen, case=kw, median_cost=med, lost_tracks=lost,
                              violations=viol, seeds=len(rs)))
        table.append(dict(row=i, change=lab, cells=cells))
        print(f"{i:>2} {lab:<72} " + " ".join(
            f"{c['median_cost']:>12.4g} L{c['lost_tracks']}/{c['seeds']} V{c['violations']:<5}"
            for c in cells))
    _write_json(args.json, dict(rows=table, runs=res))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="every scenario × controller × seed, waves on/off, "
                                     "as printed and ours (docs/controller.md)")
    p.add_argument("--seeds", type=_positive_int, default=5)
    p.add_argument("--jobs", type=_positive_int, default=2)
    p.add_argument("--controllers", default=",".join(STUDY_CONTROLLERS),
                   type=lambda t: _names(t, CONTROLLERS, "controller"))
    p.add_argument("--scenarios", default=",".join(SCENARIOS),
                   type=lambda t: _names(t, tuple(SCENARIOS), "scenario"))
    p.add_argument("--json", metavar="FILE", help="every run's metrics; figures beside it")
    _add_controller_config(p)
    p.set_defaults(handler=_cmd_study)

    p = sub.add_parser("ablation", help="RDO-MPC from as printed to ours, one change at a time")
    p.add_argument("--seeds", type=_positive_int, default=3)
    p.add_argument("--jobs", type=_positive_int, default=2)
    p.add_argument("--json", metavar="FILE")
    _add_controller_config(p)
    p.set_defaults(handler=_cmd_ablation)
