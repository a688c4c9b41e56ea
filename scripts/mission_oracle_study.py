"""How close to its plan any controller could sail the demonstration mission in the default sea
(sitl/mission_oracle.py; docs/guidance.md, "The bound on the mission").

    .venv/bin/python scripts/mission_oracle_study.py [--cruise 3] [--seeds 1-3]
        [--runs oracle,causal,held,preview,preview:20,motion,rdo-mpc,rdo-mpc-motion,
                rdo-mpc-no-waves,rdo-mpc-calm,rdo-mpc-motion+rti+current,rti,rti-motion]
        [--horizon-steps 60] [--max] [--drive-rates] [--reference FLIGHT_LOG] [--duration-s S]
        [--out results/mission_oracle] [--jobs J]

The plan is the calm-water plan at the cruise speed (``usv-demo --inprocess --calm --nav truth
--cruise U``, made once into ``--out`` and reused; ``--reference`` gives another flight log).
Per seed, in the seed's default sea on the plant's clock from the plan's first tick:

* ``oracle``: the whole sea known in advance, the whole mission in one problem (IPOPT); with
  ``--max`` also the least max lateral error, started from that solution;
* ``causal``: a nonlinear MPC on the same model from the true state, ``--horizon-steps``
  periods ahead, told the present current and wind but no waves;
* ``held``: the same, its model given the waves' mean load of the last period, held over the
  horizon (a perfect disturbance observer, no forecast: the RDO-MPC's assumption);
* ``preview``: the same, told the true waves over its horizon; ``preview:P`` over its first P
  periods only, their last load then held (the reach a wave predictor would need);
* ``motion`` (``motion:P``): told the true waves over its horizon (its first P periods) but
  evaluated where the hull would be holding its present heading and velocity over ground, as
  a load in time only: what ``usv-demo --wave-preview`` gives the RDO-MPC (the model does not
  learn how its own turning changes the waves' load);
* ``rdo-mpc``: the product's RDO-MPC in the same loop (sitl.mission_oracle.rdo_mpc_run: the
  same plant, the plan as a fixed reference, the true state); ``rdo-mpc-motion`` told the
  waves as ``motion`` is; ``rdo-mpc-no-waves`` with only the current and wind in the plant,
  ``rdo-mpc-calm`` with none of the sea (calm-water rungs of the ladder). A whole plan takes
  seconds. Each also checks the MPC's prediction: the plant run over the horizon under the
  wrench it planned, against what it predicted (the table's last lines: the heading error's
  median / 95th percentile, 1 to 6 s ahead). Modifiers: ``+rti`` its prediction re-linearised
  along its plan (autopilot/control/rti_mpc.py), ``+current`` its current-aware model, given
  the plant's present current (``rdo-mpc-motion+rti+current``);
* ``rti`` / ``rti-motion``: a linear MPC that re-linearises along its own plan, one QP per
  step (sitl.mission_oracle.rti_mpc_run), on ``causal``'s / ``motion``'s model, objective
  and information (½–4 min per plan).

One JSON per (run, seed) in ``--out`` (skipped when it exists: resumable), then a table of the
lateral error from the plan and the distance from the mission's legs (RMS / max, m), and the
plan's own distance from the legs. ``--jobs J`` > 1 runs the (run, seed) jobs on a Dask
LocalCluster on 127.0.0.1 (the ``study`` extra). An oracle solve of the whole mission at 3 m/s
takes 4–10 minutes, a causal run ≈ 15 min (over an hour when its solves stop converging), on
this 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import numpy as np

# run as a file (python scripts/NAME.py): the checkout's root on the path, for its own packages
if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scripts.loiter_study import parse_seeds, write_json
from sitl.control_cli import _run_jobs

# the RDO-MPC's runs: (told the waves along its present motion, waves in the plant, current
# and wind in the plant)
RDO_RUNS = {"rdo-mpc": (False, True, True), "rdo-mpc-motion": (True, True, True),
            "rdo-mpc-no-waves": (False, False, True), "rdo-mpc-calm": (False, False, False)}
# modifiers of an RDO-MPC run (``rdo-mpc-motion+rti+current``): the prediction re-linearised
# along its plan (config/guidance.yaml mission_mpc.prediction: rti); the current-aware model
# (config/controller.yaml ours.composite.current_aware), given the plant's present current
RDO_MODIFIERS = ("rti", "current")
RUNS = ("oracle", "causal", "held", "preview", "motion", *RDO_RUNS, "rti", "rti-motion")
FORECAST_RUNS = ("preview", "motion")  # runs told the waves, and so with a reach :P
KEYS = ("rms_lateral_to_plan_m", "max_lateral_to_plan_m", "rms_path_error_m", "max_path_error_m")


def preview_reach(run: str) -> int | None:
    """The forecast's reach in periods of a ``preview:P`` or ``motion:P`` run; None for every
    other run."""
    head, _, tail = run.partition(":")
    return int(tail) if head in FORECAST_RUNS and tail.isdigit() and int(tail) >= 1 else None


def rdo_run(run: str) -> tuple[str, tuple[str, ...]] | None:
    """(the RDO-MPC run, its modifiers) of ``rdo-mpc…[+rti][+current]``, each modifier once;
    None for every other run."""
    head, *mods = run.split("+")
    if head not in RDO_RUNS or len(set(mods)) != len(mods) or not set(mods) <= set(
            RDO_MODIFIERS):
        return None
    return head, tuple(mods)


def parse_runs(text: str) -> list[str]:
    runs = [r.strip() for r in text.split(",") if r.strip()]
    bad = [r for r in runs if r not in RUNS and preview_reach(r) is None and rdo_run(r) is None]
    if not runs or bad:
        raise ValueError(f"runs {text!r}: expected a comma list of {', '.join(RUNS)} or "
                         f"preview:P or motion:P (the waves known P >= 1 periods ahead), an "
                         f"rdo-mpc run optionally with +{' +'.join(RDO_MODIFIERS)}")
    return runs


def run_file_stem(run: str) -> str:
    """``preview:20`` → ``preview-p20``, ``motion:20`` → ``motion-p20``, ``rdo-mpc+rti`` →
    ``rdo-mpc-rti`` (a file name without the colon or plus)."""
    return run.replace(":", "-p").replace("+", "-")


def rdo_configs(mods: tuple[str, ...]):
    """(controller config, guidance config) of an RDO-MPC run's modifiers (the shipped ones
    changed as :data:`RDO_MODIFIERS` says)."""
    from autopilot.control.params import load_controller_config
    from autopilot.guidance.config import load_guidance_config

    ccfg, gcfg = load_controller_config(), load_guidance_config()
    if "rti" in mods:
        gcfg = gcfg.model_copy(update={"mission_mpc": gcfg.mission_mpc.model_copy(
            update={"prediction": "rti"})})
    if "current" in mods:
        o = ccfg.ours
        ccfg = ccfg.model_copy(update={"ours": o.model_copy(update={
            "composite": o.composite.model_copy(update={"current_aware": True})})})
    return ccfg, gcfg


def make_plan(out: Path, cruise_m_s: float) -> Path:
    """The calm-water plan at ``cruise_m_s``: a flight log of ``usv-demo --inprocess --calm
    --nav truth``, made once (written to a temporary name, renamed when complete)."""
    import tempfile

    from sitl.usv_demo import run_inprocess

    path = out / f"plan_u{cruise_m_s:g}.flightlog"
    if path.exists():
        return path
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{path.name}.part"
    tmp.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory() as d:
        summary, done = run_inprocess(Path(d) / "run", cruise_m_s=cruise_m_s, calm=True,
                                      nav="truth", flight_log=tmp, log=lambda *a, **k: None)
    if not done:
        raise RuntimeError(f"the calm-water plan at {cruise_m_s:g} m/s did not complete: "
                           f"{summary}")
    tmp.replace(path)
    return path


def one_job(job: tuple) -> dict:
    """(run, seed, reference path, duration_s, horizon_steps, max, drive_rates, out) → the
    run's metrics (also written to ``out``)."""
    from autopilot.config import load_config
    from sitl.mission_oracle import (
        rdo_mpc_run,
        receding_horizon_run,
        reference_from_flight_log,
        rti_mpc_run,
        solve_mission_oracle,
    )

    run, seed, ref_path, duration_s, horizon, want_max, drive_rates, out = job
    cfg = load_config()
    ref = reference_from_flight_log(ref_path, duration_s=duration_s)
    res: dict = {"run": run, "seed": seed, "reference": str(ref_path)}
    if run == "oracle":
        o = solve_mission_oracle(cfg, ref, seed=seed, objective="rms", drive_rates=drive_rates)
        states, u = o.pop("states"), o.pop("U_N")
        res["rms"] = o
        if want_max:
            m = solve_mission_oracle(cfg, ref, seed=seed, objective="max",
                                     drive_rates=drive_rates, init=(states, u))
            np.savez_compressed(Path(out) / f"oracle-max_s{seed}.npz", states=m.pop("states"),
                                U_N=m.pop("U_N"))
            res["max"] = m
    elif run in ("rti", "rti-motion"):
        o = rti_mpc_run(cfg, ref, seed=seed, knows_waves=run == "rti-motion",
                        horizon_steps=horizon)
        states, u = o.pop("states"), o.pop("U_N")
        res["rms"] = o
    elif rdo_run(run) is not None:
        head, mods = rdo_run(run)
        told, waves, flow = RDO_RUNS[head]
        ccfg, gcfg = rdo_configs(mods)
        o = rdo_mpc_run(cfg, ref, seed=seed, knows_waves=told, waves=waves, flow=flow,
                        check_prediction=True, controller_cfg=ccfg, guidance_cfg=gcfg)
        o["modifiers"] = list(mods)
        states, u = o.pop("states"), o.pop("U_N")
        o.pop("prediction_heading_error_deg")
        o.pop("prediction_cross_error_m")
        res["rms"] = o
    else:
        reach = preview_reach(run)
        head = run.partition(":")[0]
        o = receding_horizon_run(cfg, ref, seed=seed, knows_waves=head in FORECAST_RUNS,
                                 holds_wave_load=run == "held", preview_steps=reach,
                                 forecast_along="present-motion" if head == "motion"
                                 else "prediction", horizon_steps=horizon)
        states, u = o.pop("states"), o.pop("U_N")
        o.pop("wave_load_held", None)
        o.pop("wave_forecast_first", None)
        res["rms"] = o
    stem = run_file_stem(run)
    np.savez_compressed(Path(out) / f"{stem}_s{seed}.npz", states=states, U_N=u)
    write_json(str(Path(out) / f"{stem}_s{seed}.json"), res)
    return res


def _f(v) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v:.2f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cruise", type=float, default=3.0, help="m/s (default 3)")
    ap.add_argument("--seeds", default="1-3")
    ap.add_argument("--runs", default=",".join(RUNS))
    ap.add_argument("--horizon-steps", type=int, default=60,
                    help="causal / held / preview / motion / rti: periods of 0.1 s ahead "
                         "(default 60, the RDO-MPC's)")
    ap.add_argument("--max", action="store_true",
                    help="oracle: also the least max lateral error")
    ap.add_argument("--drive-rates", action="store_true",
                    help="oracle: add the drives' shared thrust rate to the box")
    ap.add_argument("--reference", type=Path, default=None, metavar="FLIGHT_LOG")
    ap.add_argument("--duration-s", type=float, default=None,
                    help="only the plan's first S seconds (default all of it)")
    ap.add_argument("--out", type=Path, default=Path("results/mission_oracle"))
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args(argv)
    try:
        seeds = parse_seeds(a.seeds)
        runs = parse_runs(a.runs)
        if not (math.isfinite(a.cruise) and 0.5 <= a.cruise <= 6.0):
            raise ValueError(f"--cruise must be in [0.5, 6] m/s, got {a.cruise:g}")
        if not 5 <= a.horizon_steps <= 600:
            raise ValueError(f"--horizon-steps must be in [5, 600], got {a.horizon_steps}")
        far = [r for r in runs if (preview_reach(r) or 0) > a.horizon_steps]
        if far:
            raise ValueError(f"{far[0]}: the forecast's reach must be within --horizon-steps "
                             f"({a.horizon_steps})")
        if a.duration_s is not None and not (math.isfinite(a.duration_s) and a.duration_s > 0):
            raise ValueError(f"--duration-s must be a number of seconds > 0, got {a.duration_s:g}")
        if a.jobs < 1:
            raise ValueError(f"--jobs must be >= 1, got {a.jobs}")
        if a.reference is not None and not a.reference.is_file():
            raise ValueError(f"--reference {a.reference}: no such file")
        from sitl.extras import require

        require("casadi", "the mission oracle", extra="study")
    except (ValueError, ImportError) as exc:
        print(f"mission_oracle_study: {exc}", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    ref_path = a.reference or make_plan(a.out, a.cruise)
    from sitl.mission_oracle import reference_from_flight_log

    try:  # the plan and --duration-s checked before any job starts
        reference_from_flight_log(ref_path, duration_s=a.duration_s)
    except ValueError as exc:
        print(f"mission_oracle_study: {exc}", file=sys.stderr)
        return 2
    done, jobs = {}, []
    for run in runs:
        for s in seeds:
            f = a.out / f"{run_file_stem(run)}_s{s}.json"
            if f.exists():
                done[(run, s)] = json.loads(f.read_text())
            else:
                jobs.append((run, s, str(ref_path), a.duration_s, a.horizon_steps, a.max,
                             a.drive_rates, str(a.out)))
    for r in _run_jobs(jobs, a.jobs, "mission oracle", fn=one_job):
        done[(r["run"], r["seed"])] = r
    print(f"plan: {ref_path}")
    print(f"{'run':28s} seed  lateral to plan RMS / max (m)  from the legs RMS / max (m)")
    rows = []
    for run in runs:
        for part in ("rms", "max") if run == "oracle" and a.max else ("rms",):
            label = run if part == "rms" else "oracle (max)"
            vals = []
            for s in seeds:
                r = done[(run, s)].get(part)
                if r is None:
                    continue
                vals.append(r)
                print(f"{label:28s} {s:4d}  {_f(r[KEYS[0]]):>6s} / {_f(r[KEYS[1]]):<6s}"
                      f"               {_f(r[KEYS[2]]):>6s} / {_f(r[KEYS[3]])}")
            if vals:
                med = {k: statistics.median(v[k] for v in vals) for k in KEYS}
                rows.append({"run": label, "seeds": seeds, **med})
                print(f"{label:28s} med.  {_f(med[KEYS[0]]):>6s} / {_f(med[KEYS[1]]):<6s}"
                      f"               {_f(med[KEYS[2]]):>6s} / {_f(med[KEYS[3]])}")
    for run in runs:
        for s in seeds:
            p = done[(run, s)]["rms"].get("prediction_summary")
            if p:
                cells = "  ".join(f"{k.split('_')[-1]} {_f(v[0])} / {_f(v[1])}"
                                  for k, v in p.items() if k.startswith("heading") and v)
                print(f"{run:28s} {s:4d}  its prediction's heading error (deg): {cells}")
    any_r = next(iter(done.values()))["rms"]
    print(f"the plan itself from the legs: RMS {_f(any_r['plan_rms_path_error_m'])} / max "
          f"{_f(any_r['plan_max_path_error_m'])} m")
    write_json(str(a.out / "summary.json"), {"plan": str(ref_path), "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
