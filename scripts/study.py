"""The full comparison behind docs/controller.md: every scenario × controller × seed, waves on
and off, as printed and ours.

    .venv/bin/python scripts/study.py [--seeds N] [--jobs J] [--controllers a,b] [--json FILE]

Prints one line per (scenario, controller, variant, waves): median cumulative cost over seeds,
the worst seed, lost tracks and actuator violations; with ``--json`` writes every run's metrics.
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
from autopilot.vessel import HullParams  # noqa: E402
from sitl.scenarios import SCENARIOS, observer_scores, run_scenario  # noqa: E402


def _job(a):
    scen, ctrl, printed, waves, seed = a
    cfg = load_config()
    r = run_scenario(cfg, scen, ctrl, seed=seed, as_printed=printed, waves=waves)
    m = dict(r.metrics)
    if ctrl == "rdo-mpc":
        m["observer"] = observer_scores(r.log, HullParams.from_config(cfg.vessel))
    m.pop("wall_time_s", None)
    return m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--controllers", default="mpc,mpc-wf,rdo-mpc,asmc,los-pid")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    ctrls = a.controllers.split(",")
    jobs = []
    for scen in a.scenarios.split(","):
        for ctrl in ctrls:
            for printed in ((False, True) if ctrl in ("mpc", "rdo-mpc") else (False,)):
                for waves in (True, False):
                    for seed in range(1, a.seeds + 1):
                        jobs.append((scen, ctrl, printed, waves, seed))
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        runs = list(ex.map(_job, jobs))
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
    if a.json:
        Path(a.json).write_text(json.dumps(runs, indent=2) + "\n")


if __name__ == "__main__":
    main()
