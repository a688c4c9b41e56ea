"""How far ahead can the waves' load be predicted from its own past? (a study, not the product)

The RDO-MPC told the waves' load 2–3 s ahead holds the 3 m/s plan; told none, or told the
exact load of the last period held over its horizon, it loses the heading (docs/guidance.md,
"How far ahead the waves must be known"). Explorer has no wave radar, so a forecast would have
to come from the boat's own signals: the load's past, as the disturbance observer or the model
residual sees it. This module measures the most such a predictor could give on the SITL's sea.

It takes the plant's wave load (first order and drift, the loads
:class:`sitl.wave_forecast.WaveLoadForecast` hands the MPC) on a hull held on a straight course
at a constant speed, **exactly and without noise**, and fits a linear predictor of the load
``horizon`` ahead from its last ``history`` seconds (a direct autoregression, least squares on
the first part of the record, scored on the rest). For a Gaussian sea the best predictor from
the past is linear, so what it gives here from a few seconds of exact history is about the most
a real observer of those seconds, with its noise and lag, could give.
:func:`sliding_prediction_skill` does the same for a record that is not stationary, refitted
as it goes: the load along a boat's real track (``scripts/wave_predictability_loop.py``).

The skill is 1 − MSE / Var of the load over the scored part: 1 is a perfect forecast, 0 is no
better than the mean (the incremental MPC's "no waves"), and the **hold** column is the
perfect observer (today's exact load held), which goes negative when the load reverses within
the horizon.

Caveat: the SITL's sea is a sum of ``n_components`` (60) sinusoids, so a predictor with
hundreds of taps over minutes could learn its line spectrum and forecast it as no real sea can
be forecast. The history is kept to a few encounter periods for that reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.environment import wave_load_series

__all__ = ["PredictionSkill", "prediction_skill", "sliding_prediction_skill",
           "wave_load_series"]

AXES = ("X", "Y", "N")  # the load's surge force, sway force and yaw moment (body frame)


@dataclass(frozen=True, slots=True)
class PredictionSkill:
    """Skill of forecasting a series ``horizon_s`` ahead (1 − MSE / variance, scored part)."""

    horizon_s: float
    history_s: float
    autoregression: float  # the linear predictor from the last history_s
    hold: float  # today's exact value held (a perfect observer)


def prediction_skill(y: np.ndarray, *, dt_s: float, horizon_s: float, history_s: float,
                     train_fraction: float = 0.5) -> PredictionSkill:
    """Fit y[k + P] ≈ c + Σ_{i < p} a_i y[k − i] (P = horizon_s / dt_s, p = history_s / dt_s
    taps) by least squares on the first ``train_fraction`` of ``y``, and score it and the hold
    (y[k + P] ≈ y[k]) on the rest.

    Raises ``ValueError`` if ``y`` is not a finite 1-D series, the horizon or history is not a
    positive whole number of steps, the fraction is not in (0, 1), or either part has fewer
    than 10 × (taps + 1) samples to fit or 20 to score.
    """
    y = np.asarray(y, dtype=float)
    if y.ndim != 1 or not np.isfinite(y).all():
        raise ValueError(f"y must be a finite 1-D series, got shape {y.shape}")
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s = {dt_s!r}: must be a finite number > 0")
    steps = {}
    for name, v in (("horizon_s", horizon_s), ("history_s", history_s)):
        k = round(v / dt_s) if isinstance(v, int | float) and math.isfinite(v) else 0
        if k < 1 or abs(k * dt_s - v) > 1e-6 * max(1.0, abs(v)):
            raise ValueError(f"{name} = {v!r}: must be a positive whole number of dt_s "
                             f"({dt_s} s) steps")
        steps[name] = k
    if not (isinstance(train_fraction, int | float) and 0.0 < train_fraction < 1.0):
        raise ValueError(f"train_fraction = {train_fraction!r}: must be in (0, 1)")
    big_p, p = steps["horizon_s"], steps["history_s"]
    split = round(train_fraction * y.size)
    k_fit = np.arange(p - 1, split - big_p)
    k_score = np.arange(max(split, p - 1), y.size - big_p)
    if k_fit.size < 10 * (p + 1) or k_score.size < 20:
        raise ValueError(f"{y.size} samples are too few for {p} taps {big_p} steps ahead: "
                         f"{k_fit.size} to fit (need {10 * (p + 1)}), {k_score.size} to "
                         "score (need 20)")

    def regressors(k: np.ndarray) -> np.ndarray:
        return np.column_stack([y[k - i] for i in range(p)] + [np.ones(k.size)])

    coef, *_ = np.linalg.lstsq(regressors(k_fit), y[k_fit + big_p], rcond=None)
    target = y[k_score + big_p]
    var = float(np.var(target))
    if var <= 0.0:
        raise ValueError("the scored part of y is constant: no skill to measure")
    err = target - regressors(k_score) @ coef
    hold = target - y[k_score]
    return PredictionSkill(horizon_s=big_p * dt_s, history_s=p * dt_s,
                           autoregression=1.0 - float(np.mean(err**2)) / var,
                           hold=1.0 - float(np.mean(hold**2)) / var)


def sliding_prediction_skill(target: np.ndarray, inputs: list[np.ndarray], *, dt_s: float,
                             horizon_s: float, history_s: float, tap_s: float,
                             window_s: float, every_s: float, ridge: float = 1e-3) -> float:
    """Skill of forecasting ``target`` ``horizon_s`` ahead from the ``inputs``' last
    ``history_s`` (taps every ``tap_s``), refitted every ``every_s`` on the last ``window_s``
    (least squares on the pairs whose target is already in the past): the non-stationary case,
    a boat that turns and changes speed. 1 − MSE / variance over the forecasts made.

    ``ridge`` regularises each fit (Tikhonov: λ = ridge × the mean of diag XᵀX on the taps, the
    constant not penalised). Closely spaced taps of a smooth series are nearly collinear, and an
    unregularised fit then extrapolates a change of regime (a turn) with large coefficients.

    Raises ``ValueError`` for series of other lengths than ``target`` or not finite, a time
    that is not a positive whole number of ``dt_s`` steps, or too short a record (fewer than
    20 forecasts, or a window with fewer than 10 samples per coefficient).
    """
    y = np.asarray(target, dtype=float)
    xs = [np.asarray(x, dtype=float) for x in inputs]
    if y.ndim != 1 or not np.isfinite(y).all() or not xs:
        raise ValueError("target must be a finite 1-D series and inputs a non-empty list")
    for x in xs:
        if x.shape != y.shape or not np.isfinite(x).all():
            raise ValueError(f"every input must be finite and of the target's shape {y.shape}, "
                             f"got {x.shape}")
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s = {dt_s!r}: must be a finite number > 0")
    if not (isinstance(ridge, int | float) and math.isfinite(ridge) and ridge >= 0.0):
        raise ValueError(f"ridge = {ridge!r}: must be a finite number >= 0")
    st = {}
    for name, v in (("horizon_s", horizon_s), ("history_s", history_s), ("tap_s", tap_s),
                    ("window_s", window_s), ("every_s", every_s)):
        k = round(v / dt_s) if isinstance(v, int | float) and math.isfinite(v) else 0
        if k < 1 or abs(k * dt_s - v) > 1e-6 * max(1.0, abs(v)):
            raise ValueError(f"{name} = {v!r}: must be a positive whole number of dt_s "
                             f"({dt_s} s) steps")
        st[name] = k
    big_p, win, every = st["horizon_s"], st["window_s"], st["every_s"]
    lags = np.arange(0, st["history_s"], st["tap_s"])
    n_coef = len(xs) * lags.size + 1
    if win - big_p < 10 * n_coef:
        raise ValueError(f"window_s = {window_s}: {win - big_p} pairs for {n_coef} "
                         f"coefficients, need {10 * n_coef}")
    ks = np.arange(win + lags[-1] + big_p, y.size - big_p, every)
    if ks.size < 20:
        raise ValueError(f"{y.size} samples give {ks.size} forecasts, need 20")

    def regressors(k: np.ndarray) -> np.ndarray:
        return np.column_stack([x[k - lag] for x in xs for lag in lags] + [np.ones(k.size)])

    err = np.empty(ks.size)
    penalty = np.ones(n_coef)
    penalty[-1] = 0.0  # the constant
    for i, k in enumerate(ks):
        js = np.arange(k - win, k - big_p + 1)
        x = regressors(js)
        xtx = x.T @ x
        lam = ridge * float(np.mean(np.diag(xtx)[:-1]))
        coef = np.linalg.lstsq(xtx + lam * np.diag(penalty), x.T @ y[js + big_p],
                               rcond=None)[0]
        err[i] = y[k + big_p] - float(regressors(np.array([k]))[0] @ coef)
    var = float(np.var(y[ks + big_p]))
    if var <= 0.0:
        raise ValueError("the forecast target is constant: no skill to measure")
    return 1.0 - float(np.mean(err**2)) / var


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.wave_predictability``: the table of docs/guidance.md, "A wave
    predictor from the boat's own signals"."""
    import argparse

    from autopilot.config import load_config

    p = argparse.ArgumentParser(prog="python -m sitl.wave_predictability",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--speed", type=float, default=3.0, help="m/s (default 3)")
    p.add_argument("--headings", default="30,45,135",
                   help="waves' heading off the bow, deg, comma-separated (180 head, 0 "
                        "following; default 30,45,135)")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3],
                   help="sea seeds (default 1 2 3)")
    p.add_argument("--horizons", default="1,2,3", help="s ahead (default 1,2,3)")
    p.add_argument("--histories", default="2,6,12", help="s of past (default 2,6,12)")
    p.add_argument("--duration", type=float, default=1200.0, help="s per record (default 1200)")
    a = p.parse_args(argv)
    seeds = a.seeds
    lists = {}
    for flag, text in (("--headings", a.headings), ("--horizons", a.horizons),
                       ("--histories", a.histories)):
        try:
            lists[flag] = [float(x) for x in text.split(",")]
        except ValueError:
            p.error(f"{flag} {text!r}: expected comma-separated numbers (degrees for "
                    "--headings, seconds for the others), e.g. 1,2,3")
    headings, horizons, histories = lists["--headings"], lists["--horizons"], lists["--histories"]
    cfg = load_config()
    dt = 0.2
    print(f"wave load predicted from its own exact past, {a.speed:g} m/s, straight course, "
          f"{a.duration:g} s records (fit on the first half, scored on the second); skill "
          "1 - MSE/var: autoregression (hold = today's exact load held)")
    print("| μ | load | seed | history | " + " | ".join(f"{h:g} s ahead" for h in horizons)
          + " |")
    print("| --- " * (4 + len(horizons)) + "|")
    for mu in headings:
        for seed in seeds:
            try:
                y = wave_load_series(cfg.environment, cfg.vessel, speed_m_s=a.speed,
                                     heading_rel_waves_deg=mu, seed=seed,
                                     duration_s=a.duration, dt_s=dt)
            except ValueError as exc:
                p.error(str(exc))
            for axis in (2, 1):
                for hist in histories:
                    cells = []
                    for hor in horizons:
                        try:
                            s = prediction_skill(y[:, axis], dt_s=dt, horizon_s=hor,
                                                 history_s=hist)
                        except ValueError as exc:
                            p.error(str(exc))
                        cells.append(f"{s.autoregression:5.2f} (hold {s.hold:5.2f})")
                    print(f"| {mu:g}° | {AXES[axis]} | {seed} | {hist:g} s | "
                          + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
