"""Could the autopilot forecast the waves' load from its own signals? Measured in the product's
loop (docs/guidance.md, "A wave predictor from the boat's own signals").

    .venv/bin/python scripts/wave_predictability_loop.py [--cruise 3] [--seeds 1 2 3]
        [--horizons 1,2,3] [--out results/wave_predictability] [--calm]

Per seed it runs the demonstration mission as ``usv-demo --inprocess --cruise U --seed S`` does
(the RDO-MPC as shipped, on the navigation filter's estimate) and records every control period:

* the plant's true wave load (first order and drift, as accelerations: X/m11, Y/m22, N/m33),
  at the middle of the period the controller's increment spans;
* the RDO-MPC's own one-step model residual: the measured increment of (u, v, r) against its
  model's step under the input it gave, per second. That is what the controller knows of
  the load (its model-based increments low-pass it; docs/controller.md);
* the forecast ``usv-demo --wave-preview`` would have handed the MPC (the true sea where the
  hull would be if it held its present heading and velocity over ground,
  :class:`sitl.wave_forecast.WaveLoadForecast`), 1–3 s ahead;
* the current's and the wind's load at the end of the period, through the plant's own flow
  model (as accelerations): what the controller's calm-water model on ground velocities does
  not have, the current's Munk moment most of all.

It then scores forecasts of the true load ``H`` s ahead (1 − MSE / variance; 1 perfect, 0 the
mean), each refitted every 0.5 s on the last 120 s (``sitl.wave_predictability.
sliding_prediction_skill``, taps every 0.2 s over 3 s): from the load's own exact past along
the boat's track, from the residual's past, and from the residual band-passed to the waves'
encounter band (0.08–0.35 Hz, causal); and the hold (today's load) and the straight-line
oracle. The instrumentation wraps ``RdoMpcController.step`` and the truth log's writer for the
run; the autopilot's code is not changed. ``--calm`` flies the same mission in calm water and
prints only the residual's standard deviation: what of it is not the sea (the estimate's
noise differenced over a period, the model's error). ``--no-waves`` keeps the current and the
wind; ``--nav truth`` runs the controller on the plant's true state instead of the estimate.
Together they split the residual: in calm water on the truth it is the model's error alone.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

AXES = {"v": 1, "r": 2}  # sway, yaw (the surge load is small and not what turns the heading)


def record(seed: int, cruise_m_s: float, horizons_s: list[float], run_dir: Path,
           sim_limit_s: float = 1500.0, calm: bool = False, nav: str = "filter",
           no_waves: bool = False) -> dict:
    """One mission on the product path; per control period the true load, the residual and the
    straight-line oracle's forecasts (arrays), and the run's summary."""
    import autopilot.control.rdo_mpc as rdo
    import sitl.plant_process as pp
    from sitl import usv_demo

    ctl_rows: list[list[float]] = []
    plant: list = []
    orig_step, orig_write = rdo.RdoMpcController.step, pp.TruthCsv.write

    def step(self, t_s, state, reference, applied_prev):
        x_prev, f_prev = self._x_prev, self._f_prev
        out = orig_step(self, t_s, state, reference, applied_prev)
        if x_prev is None or f_prev is None or not plant:
            return out
        dx = self._x_prev - x_prev
        raw = (dx - f_prev)[3:] / self.period_s  # ψ (index 2) is not used
        p = plant[0]
        st = p.state
        env = p.environment
        inv_m = (1.0 / self.hull.m11, 1.0 / self.hull.m22, 1.0 / self.hull.m33)
        # the period's mid-point (the increment spans t − T_s … t), the plant's pose there
        w = env.wave_forces(st.t_s - 0.5 * self.period_s, st.x_m, st.y_m, st.psi_rad)
        true = [(w[i] + w[i + 3]) * inv_m[i] for i in range(3)]
        c, s = math.cos(st.psi_rad), math.sin(st.psi_rad)
        vn, ve = st.u_m_s * c - st.v_m_s * s, st.u_m_s * s + st.v_m_s * c
        oracle = []
        for h in horizons_s:
            wh = env.wave_forces(st.t_s - 0.5 * self.period_s + h, st.x_m + vn * h,
                                 st.y_m + ve * h, st.psi_rad)
            oracle += [(wh[i] + wh[i + 3]) * inv_m[i] for i in range(3)]
        # the current's and the wind's load now, through the plant's own flow model: what the
        # controller's calm-water, ground-velocity model does not have (the current's Munk
        # moment, most of all)
        flow = (p._flow(c, s, st.u_m_s, st.v_m_s, st.r_rad_s, env.flow_velocities_ned_m_s)
                if p._env_flow else (0.0, 0.0, 0.0))
        flow_acc = [f * k for f, k in zip(flow, inv_m, strict=True)]
        ctl_rows.append([t_s, *raw, *true, *oracle, *flow_acc])
        return out

    def write(self, node):
        if not plant:
            plant.append(node.plant)
        orig_write(self, node)

    rdo.RdoMpcController.step, pp.TruthCsv.write = step, write
    try:
        summary, _ = usv_demo.run_inprocess(run_dir, controller="rdo-mpc",
                                            cruise_m_s=cruise_m_s, seed=seed, calm=calm,
                                            no_waves=no_waves, nav=nav,
                                            sim_limit_s=sim_limit_s, log=lambda *a: None)
    finally:
        rdo.RdoMpcController.step, pp.TruthCsv.write = orig_step, orig_write
    if not ctl_rows:
        raise RuntimeError("no control period was recorded")
    return {"rows": np.array(ctl_rows), "summary": summary}


def score(rows: np.ndarray, horizons_s: list[float], dt_s: float) -> dict:
    from scipy.signal import butter, lfilter

    from sitl.wave_predictability import sliding_prediction_skill

    # one control instance records every period it runs; keep strictly increasing times
    keep = np.r_[True, np.diff(rows[:, 0]) > 0.5 * dt_s]
    rows = rows[keep]
    band_b, band_a = butter(2, [0.08, 0.35], btype="band", fs=1.0 / dt_s)
    out: dict = {}
    for name, i in AXES.items():
        res, true = rows[:, 1 + i], rows[:, 4 + i]
        flow = rows[:, 7 + 3 * len(horizons_s) + i]
        band = lfilter(band_b, band_a, res)
        kw = {"dt_s": dt_s, "history_s": 3.0, "tap_s": 0.2, "window_s": 120.0,
              "every_s": 0.5}
        axis = {"std_true": float(true.std()), "std_residual": float(res.std()),
                "std_residual_minus_true": float((res - true).std()),
                "std_flow": float(flow.std()),
                "std_residual_minus_loads": float((res - true - flow).std()),
                "corr_residual_true": float(np.corrcoef(res, true)[0, 1]), "horizons": {}}
        for j, h in enumerate(horizons_s):
            k = round(h / dt_s)
            target, now = true[k:], true[:-k]
            var = float(np.var(target))
            oracle = rows[:-k, 7 + 3 * j + i]
            axis["horizons"][f"{h:g}"] = {
                "own_past": sliding_prediction_skill(true, [true], horizon_s=h, **kw),
                "residual": sliding_prediction_skill(true, [res], horizon_s=h, **kw),
                "residual_band": sliding_prediction_skill(true, [band], horizon_s=h, **kw),
                "hold": 1.0 - float(np.mean((target - now) ** 2)) / var,
                "oracle_straight": 1.0 - float(np.mean((target - oracle) ** 2)) / var,
            }
        out[name] = axis
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cruise", type=float, default=3.0, help="m/s (default 3)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--horizons", default="1,2,3", help="s ahead, comma-separated")
    p.add_argument("--out", type=Path, default=None,
                   help="write one JSON per seed here (default: only print)")
    sea = p.add_mutually_exclusive_group()  # as tracking_study's: one sea at a time
    sea.add_argument("--calm", action="store_true",
                     help="calm water: print the residual's std only (no load to forecast)")
    sea.add_argument("--no-waves", action="store_true",
                     help="current and wind, no waves: print the residual's std only (the "
                          "model's error in the current and wind)")
    p.add_argument("--nav", choices=("filter", "truth"), default="filter",
                   help="the controller's state: the navigation filter's estimate (the product, "
                        "default) or the plant's truth (what of the residual is the estimate's)")
    a = p.parse_args(argv)
    try:
        horizons = [float(x) for x in a.horizons.split(",")]
    except ValueError:
        p.error(f"--horizons {a.horizons!r}: expected seconds like 1,2,3")
    if not all(math.isfinite(h) and h > 0 and abs(round(h * 10) - h * 10) < 1e-9
               for h in horizons):
        p.error(f"--horizons {a.horizons!r}: each must be > 0 and a multiple of 0.1 s")
    if not (math.isfinite(a.cruise) and 0.0 < a.cruise <= 6.0):
        p.error(f"--cruise {a.cruise}: must be in (0, 6] m/s")
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
    if not (a.calm or a.no_waves):
        print(f"the true wave load forecast H s ahead, {a.cruise:g} m/s, skill 1 - MSE/var: "
              "own exact past | the residual's past | band-passed residual | hold | "
              "straight-line oracle")
    for seed in a.seeds:
        with tempfile.TemporaryDirectory() as tmp:
            rec = record(seed, a.cruise, horizons, Path(tmp), calm=a.calm, nav=a.nav,
                         no_waves=a.no_waves)
        if a.calm or a.no_waves:
            rows = rec["rows"]
            sd = rows[:, 1:4].std(axis=0)
            rest = (rows[:, 1:4] - rows[:, -3:]).std(axis=0)
            setting = "calm" if a.calm else "no waves"
            print(f"seed {seed} {setting} ({a.nav}): residual std u {sd[0]:.3g} m/s², "
                  f"v {sd[1]:.3g} m/s², r {sd[2]:.3g} rad/s²; less the current's and the "
                  f"wind's load: {rest[0]:.3g}, {rest[1]:.3g}, {rest[2]:.3g}")
            continue
        result = {"seed": seed, "cruise_m_s": a.cruise, "nav": a.nav,
                  "rms_cross_track_m": rec["summary"].get("rms_cross_track_m"),
                  "axes": score(rec["rows"], horizons, 0.1)}
        for name, ax in result["axes"].items():
            print(f"seed {seed} {name}: corr(residual, true) {ax['corr_residual_true']:.2f}, "
                  f"std true {ax['std_true']:.3g}, residual {ax['std_residual']:.3g}, "
                  f"residual − true {ax['std_residual_minus_true']:.3g}; current and wind "
                  f"{ax['std_flow']:.3g}, residual − both {ax['std_residual_minus_loads']:.3g}")
            for h, s in ax["horizons"].items():
                print(f"   {h} s: {s['own_past']:5.2f} | {s['residual']:5.2f} | "
                      f"{s['residual_band']:5.2f} | {s['hold']:5.2f} | "
                      f"{s['oracle_straight']:5.2f}")
        if a.out is not None:
            path = a.out / f"seed{seed}.json"
            tmp_path = path.with_suffix(".json.tmp")
            tmp_path.write_text(json.dumps(result, indent=2) + "\n")
            tmp_path.replace(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
