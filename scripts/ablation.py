"""Ablation of RDO-MPC, from the paper's parameters (as printed) to ours, one change at a time.

    .venv/bin/python scripts/ablation.py [--seeds N] [--jobs J] [--json FILE]

Each row applies one more change of config/controller.yaml's ``ours`` set on top of the
previous row, starting from ``as_printed``; every row runs Test 1 (default environment),
Test 1 with waves off, and Test 2 in calm water, over N seeds, and reports the median
cumulative cost, lost tracks and actuator violations. Compare with ``mpc`` and ``mpc-wf``
from ``usv-sim table4``.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from autopilot.config import load_config  # noqa: E402
from autopilot.control.params import ControllerConfig, load_controller_config  # noqa: E402
from sitl.scenarios import run_scenario  # noqa: E402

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
CASES = [
    ("test1", dict()),
    ("test1", dict(waves=False)),
    ("test2", dict(environment=False)),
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
    cur = cur.model_copy(update=dict(composite=ours.composite, mpc=ours.mpc))
    rows.append((COMPOSITE_STEP[0], cc.model_copy(update=dict(as_printed=cur))))
    return rows


def _job(args):
    row, label, ccfg, scen, kw, seed = args
    r = run_scenario(load_config(), scen, "rdo-mpc", seed=seed, as_printed=True,
                     controller_cfg=ccfg, **kw)
    m = r.metrics
    return dict(row=row, label=label, scenario=scen, case=json.dumps(kw), seed=seed,
                cost=m["cumulative_cost"], error_cost=m["error_cost"], lost=m["lost_track"],
                violations=m["actuator_violations"]["magnitude"]
                + m["actuator_violations"]["rate"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    cc = load_controller_config()
    confs = configurations(cc)
    jobs = [(i, lab, c, scen, kw, seed) for i, (lab, c) in enumerate(confs)
            for scen, kw in CASES for seed in range(1, a.seeds + 1)]
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        res = list(ex.map(_job, jobs))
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
    if a.json:
        Path(a.json).write_text(json.dumps(dict(rows=table, runs=res), indent=2) + "\n")


if __name__ == "__main__":
    main()
