"""The oracle study of docs/limits.md: oracle and every controller on Tests 1–3, per seed.

    python scripts/oracle_study.py --seeds 1,2,3 [--tests test2,test1,test3] [--waves on,off]
                                   [--out results/oracle] [--controllers ...]

One JSON per (test, seed, waves) in ``--out`` (skipped when it exists: resumable), then
``summary.json`` with the ratios J / J_oracle. Run it under ``nice``: one oracle solve of Test 2
is a few minutes of IPOPT.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np

from autopilot.config import load_config
from sitl.oracle import solve_oracle
from sitl.scenarios import CONTROLLERS, run_scenario


def _warm_start(out: Path, test: str, seed: int, w: str):
    """IPOPT's starting point: an earlier solution of the same test (the same seed without
    waves, else another seed), else None (on the reference)."""
    cands = [f"{test}_s{seed}_waves-off"] if w == "on" else []
    cands += [f"{test}_s{s}_waves-{w}" for s in (1, 2, 3, 4, 5) if s != seed]
    cands += [f"{test}_s{s}_waves-off" for s in (1, 2, 3, 4, 5) if s != seed]
    # (Test 3 is not started from Test 2's solution: the same reference for 100 s, but its
    # hull is perturbed, and from there IPOPT stopped at 400 iterations on seeds 1–3, where a
    # cold start converges in 41–62 s)
    for c in cands:
        f = out / f"{c}.npz"
        if f.exists():
            d = np.load(f)
            return d["states"], d["U_N"], c
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--tests", default="test2,test1,test3")
    ap.add_argument("--waves", default="off,on")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--out", default="results/oracle")
    args = ap.parse_args(argv)
    cfg = load_config()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for w in args.waves.split(","):
        waves = w == "on"
        for test in args.tests.split(","):
            for seed in (int(s) for s in args.seeds.split(",")):
                f = out / f"{test}_s{seed}_waves-{w}.json"
                if f.exists():
                    rows.append(json.loads(f.read_text()))
                    continue
                init = _warm_start(out, test, seed, w)
                o = solve_oracle(cfg, test, seed=seed, waves=waves, max_iter=2000,
                                 init=init[:2] if init else None)
                np.savez_compressed(out / f"{test}_s{seed}_waves-{w}.npz", U_N=o.pop("U_N"),
                                    states=o.pop("states"))
                o["warm_start"] = None if init is None else init[2]
                row = {"test": test, "seed": seed, "waves": waves, "oracle": o, "controllers": {}}
                for name in args.controllers.split(","):
                    m = run_scenario(cfg, test, name, seed=seed, waves=waves).metrics
                    row["controllers"][name] = {
                        "cumulative_cost": m["cumulative_cost"], "held": not m["lost_track"],
                        "ratio_to_oracle": m["cumulative_cost"] / o["cumulative_cost"],
                        "max_cross_track_m": m["max_abs_cross_track_m"]}
                f.write_text(json.dumps(row, indent=1) + "\n")
                print(f"{test} seed {seed} waves {w}: oracle J {o['cumulative_cost']:.4g} "
                      f"held {o['held']} ({o['ipopt_status']}, {o['solve_s']:.0f} s); "
                      + ", ".join(f"{k} {v['ratio_to_oracle']:.3g}×"
                                  f"{'' if v['held'] else ' LOST'}"
                                  for k, v in row["controllers"].items()), flush=True)
                rows.append(row)
    summary = []
    for w in (True, False):
        for test in sorted({r["test"] for r in rows}):
            sel = [r for r in rows if r["test"] == test and r["waves"] == w]
            if not sel:
                continue
            ent = {"test": test, "waves": w, "seeds": [r["seed"] for r in sel],
                   "oracle_J": [r["oracle"]["cumulative_cost"] for r in sel],
                   "oracle_held": [r["oracle"]["held"] for r in sel], "ratio_median": {},
                   "held": {}}
            for name in sel[0]["controllers"]:
                ent["ratio_median"][name] = statistics.median(
                    r["controllers"][name]["ratio_to_oracle"] for r in sel)
                ent["held"][name] = sum(r["controllers"][name]["held"] for r in sel)
            summary.append(ent)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
