"""LOITER on the product path over seeds: from rest, after drifting, and entered under way from
AUTO (docs/guidance.md, "LOITER" and "LOITER entered under way").

    .venv/bin/python scripts/loiter_study.py [--seeds 1-10] [--entries rest,adrift10,auto2]
        [--loiter-s 300] [--no-waves] [--controller-config FILE] [--guidance-config FILE]
        [--jobs J] [--json FILE]

Each run is `usv-demo --inprocess --controller rdo-mpc --seed S --loiter-s 300` with, per entry,
``rest`` (nothing else), ``adriftT`` (``--loiter-after-s T``: T s adrift, disarmed, first) or
``autoU`` (``--cruise U --loiter-from-auto-s 60``: 60 s of the mission in AUTO at U m/s, then
LOITER under way, held at the stopping point) or ``guided`` (``--guided-to 28,28``: GUIDED
from rest to the point 40 m north-east, as the gateway process test does, then held for the
hold time from the arrival; also the max over the first 40 s). It prints, per entry, the true
p95 distance from the held point over the whole hold and after its first minute, per seed,
with the median and how many seeds are within the issue's 3 m. ``--no-waves`` runs them in
current and wind only (``usv-demo --no-waves``: the issue's setting for station keeping).
``--controller-config`` / ``--guidance-config`` fly every run on those files, as
``usv-autopilot`` takes them (e.g. ``mission_mpc.prediction: rti``); they are checked before
any run starts.
The runs are deterministic (lockstep on the plant's clock); --jobs J > 1 runs them on a Dask
LocalCluster of J workers on 127.0.0.1 (the `study` extra), as `usv-sim study` does; --jobs 1
in this process.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys
import tempfile
from pathlib import Path

from autopilot.config import ConfigError
from autopilot.main import add_mission_config_arguments
from autopilot.mission_mpc import load_mission_configs
from sitl.control_cli import _run_jobs

TARGET_M = 3.0  # issue 10: p95 within 3 m
_ENTRY = re.compile(r"^(rest|guided|adrift(\d+(?:\.\d+)?)|auto(\d+(?:\.\d+)?))$")
AUTO_BEFORE_S = 60.0
GUIDED_TARGET_NE_M = (28.0, 28.0)  # tests/test_can_sitl_processes.py's GUIDED point


def parse_entry(text: str) -> tuple[str, float]:
    """"rest" → ("rest", 0); "adrift10" → ("adrift", 10 s); "auto3" → ("auto", 3 m/s);
    "guided" → ("guided", 0)."""
    m = _ENTRY.match(text.strip())
    if m is None:
        raise ValueError(f"entry {text!r}: expected rest, adriftT (T s adrift, e.g. adrift10), "
                         "autoU (under way from AUTO at U m/s, e.g. auto3) or guided")
    if m.group(2) is not None:
        return "adrift", float(m.group(2))
    if m.group(3) is not None:
        u = float(m.group(3))
        if not 0.0 < u <= 6.0:
            raise ValueError(f"entry {text!r}: the cruise speed must be in (0, 6] m/s")
        return "auto", u
    return m.group(1), 0.0


def parse_seeds(text: str) -> list[int]:
    """"1-10" or "1,3,5" (seeds ≥ 0)."""
    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-", 1))
            seeds = list(range(lo, hi + 1))
        else:
            seeds = [int(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(
            f"seeds {text!r}: expected a range like 1-10 or a list like 1,3,5") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"seeds {text!r}: need at least one seed, all >= 0")
    return seeds


def one_run(job: tuple) -> dict:
    """One LOITER run on the product path; the summary of `usv-demo --inprocess --loiter-s`.
    ``job`` is (entry, seed, loiter_s, no_waves[, controller_config, guidance_config]), the
    files absolute paths or None (the shipped ones)."""
    from sitl.usv_demo import run_inprocess

    entry, seed, loiter_s, no_waves = job[:4]
    ccfg, gcfg = job[4:6] if len(job) > 4 else (None, None)
    kind, value = parse_entry(entry)
    kw: dict = {"loiter_s": loiter_s, "no_waves": no_waves,
                "controller_config": None if ccfg is None else Path(ccfg),
                "guidance_config": None if gcfg is None else Path(gcfg)}
    if kind == "adrift":
        kw["loiter_after_s"] = value
    elif kind == "auto":
        kw.update(cruise_m_s=value, loiter_from_auto_s=AUTO_BEFORE_S)
    elif kind == "guided":
        kw["guided_to_ne_m"] = GUIDED_TARGET_NE_M
    with tempfile.TemporaryDirectory(prefix="loiter-study-") as d:
        summary, _ok = run_inprocess(Path(d) / "run", controller="rdo-mpc", seed=seed,
                                     log=lambda _m: None, **kw)
    return {"entry": entry, "seed": seed, **{k: summary.get(k) for k in (
        "p95_distance_m", "p95_distance_after_60s_m", "max_distance_m", "speed_at_switch_m_s",
        "hold_point_ahead_m", "max_past_point_m", "p95_estimate_distance_m",
        "p95_estimate_distance_after_60s_m", "max_distance_first_40s_m", "arrival_s",
        "waves", "mpc_prediction", "controller_config", "guidance_config")}}


def summarise(runs: list[dict], entries: list[str]) -> list[dict]:
    """Per entry: the seeds' p95 (whole hold, after the first minute), medians, within 3 m."""
    out = []
    for e in entries:
        rows = [r for r in runs if r["entry"] == e]
        whole = [r["p95_distance_m"] for r in rows]
        late = [r["p95_distance_after_60s_m"] for r in rows
                if r["p95_distance_after_60s_m"] is not None]
        first = [r["max_distance_first_40s_m"] for r in rows
                 if r.get("max_distance_first_40s_m") is not None]  # guided only
        out.append({
            "entry": e, "seeds": [r["seed"] for r in rows], "p95_m": whole,
            "median_p95_m": statistics.median(whole) if whole else None,
            "within_target": sum(v <= TARGET_M for v in whole),
            "p95_after_60s_m": late,
            "median_p95_after_60s_m": statistics.median(late) if late else None,
            "within_target_after_60s": sum(v <= TARGET_M for v in late),
            "median_max_first_40s_m": statistics.median(first) if first else None,
        })
    return out


def _fmt(v: float | None) -> str:
    return "—" if v is None else f"{v:.2f}"


def write_json(path: str, data: dict) -> None:
    """``data`` as JSON at ``path`` (its folder made), through a temporary file renamed into
    place: never a half-written file."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(p)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-10", help="a range like 1-10 or a list like 1,3,5")
    ap.add_argument("--entries", default="rest,adrift10,adrift60,auto2,auto3",
                    help="comma-separated: rest, adriftT, autoU, guided (default: the five "
                         "LOITER entries)")
    ap.add_argument("--loiter-s", type=float, default=300.0, help="hold time (default 300 s)")
    ap.add_argument("--no-waves", action="store_true",
                    help="current and wind only (the issue's setting for station keeping)")
    add_mission_config_arguments(ap)  # the autopilot's own, passed on to each run
    ap.add_argument("--jobs", type=int, default=2, help="Dask workers (1: in this process)")
    ap.add_argument("--json", default=None, help="write the runs and the summary here")
    a = ap.parse_args(argv)
    try:
        seeds = parse_seeds(a.seeds)
        entries = [e.strip() for e in a.entries.split(",") if e.strip()]
        if not entries:
            raise ValueError("--entries: give at least one of rest, adriftT, autoU, guided")
        for e in entries:
            parse_entry(e)
        if not (math.isfinite(a.loiter_s) and a.loiter_s > 0.0):
            raise ValueError(f"--loiter-s must be a positive number of seconds, got {a.loiter_s}")
        if a.jobs < 1:
            raise ValueError(f"--jobs must be >= 1, got {a.jobs}")
        try:  # before any run starts
            load_mission_configs(a.controller_config, a.guidance_config)
        except ConfigError as exc:
            raise ValueError(str(exc)) from None
    except ValueError as exc:
        print(f"loiter_study: {exc}", file=sys.stderr)
        return 2
    paths = [None if p is None else str(p.resolve())
             for p in (a.controller_config, a.guidance_config)]
    jobs = [(e, s, a.loiter_s, a.no_waves, *paths) for e in entries for s in seeds]
    runs = _run_jobs(jobs, a.jobs, "LOITER study", fn=one_run)
    table = summarise(runs, entries)
    for row in table:
        fmt = " ".join(f"{v:.2f}" for v in row["p95_m"])
        late = " ".join(f"{v:.2f}" for v in row["p95_after_60s_m"])
        print(f"{row['entry']:>9}: p95 {fmt} | median {row['median_p95_m']:.2f} m, "
              f"<= {TARGET_M:g} m on {row['within_target']}/{len(row['p95_m'])}; "
              f"after 60 s {late} | median {_fmt(row['median_p95_after_60s_m'])} m, "
              f"<= {TARGET_M:g} m on {row['within_target_after_60s']}/"
              f"{len(row['p95_after_60s_m'])}"
              + (f"; max in the first 40 s, median {row['median_max_first_40s_m']:.2f} m"
                 if row["median_max_first_40s_m"] is not None else ""))
    if a.json:
        write_json(a.json, {"controller_config": paths[0], "guidance_config": paths[1],
                            "runs": runs, "summary": table})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
