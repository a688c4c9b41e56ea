"""sitl/wave_predictability.py and scripts/wave_predictability_loop.py: how far ahead the waves'
load can be forecast from its own past (docs/guidance.md, "A wave predictor from the boat's own
signals")."""

from __future__ import annotations

import math

import numpy as np
import pytest

import autopilot.control.rdo_mpc as rdo
import sitl.plant_process as pp
from autopilot.config import load_config
from scripts import wave_predictability_loop as loop
from sitl.wave_predictability import (
    main,
    prediction_skill,
    sliding_prediction_skill,
    wave_load_series,
)

DT = 0.2


def _sine(n: int, period_s: float, dt: float = DT) -> np.ndarray:
    return np.sin(2.0 * math.pi * np.arange(n) * dt / period_s)


def test_a_sinusoid_is_forecast_exactly_and_its_hold_half_a_period_ahead_is_minus_three():
    s = prediction_skill(_sine(2000, 6.0), dt_s=DT, horizon_s=3.0, history_s=1.0)
    assert s.autoregression > 0.999
    # y(t + T/2) = −y(t): the held value is off by 2 y, MSE 4 var, skill −3
    assert s.hold == pytest.approx(-3.0, abs=0.02)
    assert (s.horizon_s, s.history_s) == (3.0, 1.0)


def test_white_noise_has_no_skill_at_any_horizon():
    y = np.random.default_rng(7).standard_normal(6000)
    for h in (0.2, 1.0, 3.0):
        s = prediction_skill(y, dt_s=DT, horizon_s=h, history_s=2.0)
        assert abs(s.autoregression) < 0.03, h
        assert s.hold == pytest.approx(-1.0, abs=0.1)  # two independent draws: MSE 2 var


def test_the_fit_uses_only_the_first_part():
    # the first half one sinusoid, the second another: five taps forecast both exactly if
    # fitted on both, but fitted on the first alone the forecast of the second fails
    y = np.r_[_sine(3000, 6.0), _sine(3000, 4.0)]
    assert prediction_skill(y, dt_s=DT, horizon_s=1.0, history_s=1.0).autoregression < 0.5


@pytest.mark.parametrize(("kw", "phrase"), [
    ({"y": np.array([1.0, np.nan] * 500)}, "finite 1-D"),
    ({"y": np.ones((10, 2))}, "finite 1-D"),
    ({"dt_s": 0.0}, "dt_s"),
    ({"horizon_s": 0.3}, "horizon_s = 0.3: must be a positive whole number"),
    ({"horizon_s": -1.0}, "horizon_s"),
    ({"history_s": float("nan")}, "history_s"),
    ({"train_fraction": 1.0}, "train_fraction"),
    ({"y": _sine(100, 6.0), "history_s": 4.0}, "too few"),
    ({"y": np.ones(2000)}, "constant"),
])
def test_bad_inputs_to_the_fixed_fit_say_what_is_allowed(kw, phrase):
    args = {"y": _sine(2000, 6.0), "dt_s": DT, "horizon_s": 1.0, "history_s": 1.0} | kw
    y = args.pop("y")
    with pytest.raises(ValueError, match=phrase):
        prediction_skill(y, **args)


def test_the_sliding_fit_follows_a_change_of_frequency_the_fixed_fit_cannot():
    # a boat that turns: the encounter period goes from 6 s to 4 s half-way
    t = np.arange(6000) * DT
    y = np.where(t < 600.0, np.sin(2 * math.pi * t / 6.0), np.sin(2 * math.pi * t / 4.0))
    fixed = prediction_skill(y, dt_s=DT, horizon_s=2.0, history_s=1.0).autoregression
    sliding = sliding_prediction_skill(y, [y], dt_s=DT, horizon_s=2.0, history_s=1.0,
                                       tap_s=0.2, window_s=60.0, every_s=1.0)
    assert fixed < 0.5
    assert sliding > 0.95


def test_the_sliding_fit_forecasts_from_another_series_that_leads_the_target():
    # the input leads the target by 2 s: a perfect regressor 2 s ahead; noise is not
    rng = np.random.default_rng(3)
    x = np.convolve(rng.standard_normal(4000), np.ones(5) / 5, mode="same")
    y = np.r_[np.zeros(10), x[:-10]]  # y[k] = x[k − 10]
    kw = {"dt_s": DT, "horizon_s": 2.0, "history_s": 1.0, "tap_s": 0.2, "window_s": 100.0,
          "every_s": 1.0}
    assert sliding_prediction_skill(y, [x], **kw) > 0.99
    assert abs(sliding_prediction_skill(y, [rng.standard_normal(4000)], **kw)) < 0.1


@pytest.mark.parametrize(("kw", "phrase"), [
    ({"inputs": []}, "non-empty"),
    ({"inputs": [np.ones(10)]}, "the target's shape"),
    ({"tap_s": 0.3}, "tap_s"),
    ({"window_s": 4.0}, "window_s = 4.0: .* need"),
    ({"target": _sine(330, 6.0), "inputs": [_sine(330, 6.0)]}, "forecasts, need 20"),
])
def test_bad_inputs_to_the_sliding_fit_say_what_is_allowed(kw, phrase):
    y = _sine(3000, 6.0)
    args = {"target": y, "inputs": [y], "dt_s": DT, "horizon_s": 1.0, "history_s": 1.0,
            "tap_s": 0.2, "window_s": 60.0, "every_s": 1.0} | kw
    with pytest.raises(ValueError, match=phrase):
        sliding_prediction_skill(args.pop("target"), args.pop("inputs"), **args)


def test_from_astern_at_3_m_s_the_sim_sea_is_forecast_3_s_ahead_but_not_from_ahead():
    """The encounter frequency ω − k U cos β has its turning point near the sea's peak from
    astern at 3 m/s, so the long-crested sea's yaw moment comes as a near-sinusoid; from ahead
    the encounter spreads the band."""
    cfg = load_config()

    def skill(mu, u):
        y = wave_load_series(cfg.environment, cfg.vessel, speed_m_s=u,
                             heading_rel_waves_deg=mu, duration_s=600.0)[:, 2]
        return prediction_skill(y, dt_s=DT, horizon_s=3.0, history_s=2.0).autoregression

    assert skill(30.0, 3.0) > 0.9
    assert skill(135.0, 3.0) < 0.3


def test_the_series_is_the_plants_load_in_the_body_frame():
    cfg = load_config()
    head = wave_load_series(cfg.environment, cfg.vessel, speed_m_s=3.0,
                            heading_rel_waves_deg=180.0, duration_s=60.0)
    quarter = wave_load_series(cfg.environment, cfg.vessel, speed_m_s=3.0,
                               heading_rel_waves_deg=135.0, duration_s=60.0)
    assert head.shape == (300, 3)
    # head seas: the box's first-order yaw moment and sway force vanish (sin 2β, sin β = 0)
    assert np.abs(head[:, 2]).max() < 1e-6 * np.abs(quarter[:, 2]).max()
    assert np.abs(head[:, 1]).max() < 1e-6 * np.abs(quarter[:, 1]).max()
    assert np.abs(head[:, 0]).std() > 100.0


@pytest.mark.parametrize(("kw", "phrase"), [
    ({"speed_m_s": -1.0}, "speed_m_s"), ({"heading_rel_waves_deg": math.inf}, "heading"),
    ({"duration_s": 0.0}, "duration_s"), ({"dt_s": 0.5, "duration_s": 10.0}, "64 samples")])
def test_bad_inputs_to_the_series_say_what_is_allowed(kw, phrase):
    cfg = load_config()
    args = {"speed_m_s": 3.0, "heading_rel_waves_deg": 30.0, "duration_s": 60.0} | kw
    with pytest.raises(ValueError, match=phrase):
        wave_load_series(cfg.environment, cfg.vessel, **args)


def test_the_command_prints_the_table(capsys):
    assert main(["--seeds", "1", "--headings", "30", "--horizons", "2", "--histories", "2",
                 "--duration", "300"]) == 0
    out = capsys.readouterr().out
    assert "| 30° | N | 1 | 2 s |" in out and "| 30° | Y | 1 | 2 s |" in out


def test_the_loop_records_the_residual_and_the_true_load_and_restores_the_code(tmp_path):
    orig = rdo.RdoMpcController.step, pp.TruthCsv.write
    rec = loop.record(1, 3.0, [1.0], tmp_path, sim_limit_s=40.0)
    assert (rdo.RdoMpcController.step, pp.TruthCsv.write) == orig
    rows = rec["rows"]
    assert rows.shape[1] == 1 + 3 + 3 + 3 + 3
    assert np.isfinite(rows).all()
    assert rows.shape[0] > 300  # the controller's periods, arming and 40 s of AUTO
    # the residual sees the load: correlated with it in yaw (0.5–0.6 over whole missions)
    assert np.corrcoef(rows[:, 3], rows[:, 6])[0, 1] > 0.2
    # the straight-line oracle 1 s ahead is the true load 1 s later, roughly
    k = 10
    lead = np.corrcoef(rows[:-k, 9], rows[k:, 6])[0, 1]
    assert lead > 0.5


def test_the_loop_scores_each_forecast_against_the_true_load_ahead():
    # synthetic rows: the true yaw load a 6 s sinusoid, the residual = the load + noise, the
    # straight-line oracle exact 1 s ahead; the sway columns noise
    rng = np.random.default_rng(5)
    n, dt = 3000, 0.1
    t = np.arange(n) * dt
    true_r = np.sin(2 * math.pi * t / 6.0)
    rows = np.zeros((n, 13))  # the last three: the current's and wind's load, none here
    rows[:, 0] = t
    rows[:, 3] = true_r + 1.0 * rng.standard_normal(n)  # residual, r
    rows[:, 2] = rng.standard_normal(n)  # residual, v
    rows[:, 5] = rng.standard_normal(n)  # true, v
    rows[:, 6] = true_r
    rows[:, 9] = np.sin(2 * math.pi * (t + 1.0) / 6.0)  # oracle 1 s ahead, r
    rows[:, 8] = rng.standard_normal(n)
    s = loop.score(rows, [1.0], dt)
    r = s["r"]["horizons"]["1"]
    assert r["own_past"] > 0.99
    assert r["oracle_straight"] == pytest.approx(1.0, abs=1e-9)
    # 1 s of a 6 s sine: y(t+1) − y(t) has MSE 2 (1 − cos 60°) var = var, skill 0
    assert r["hold"] == pytest.approx(0.0, abs=0.02)
    assert 0.5 < r["residual"] < 0.99  # the noise costs it, the sine is still found
    assert s["v"]["horizons"]["1"]["own_past"] < 0.1
    assert s["r"]["corr_residual_true"] == pytest.approx(np.corrcoef(rows[:, 3], true_r)[0, 1])
    # what is left of the residual once the wave load and the current's and wind's are taken
    rows[:, 12] = 0.5 * rng.standard_normal(n)
    rows[:, 3] += rows[:, 12]
    s = loop.score(rows, [1.0], dt)["r"]
    assert s["std_flow"] == pytest.approx(rows[:, 12].std())
    assert s["std_residual_minus_loads"] == pytest.approx((rows[:, 3] - true_r - rows[:, 12]).std())
    assert s["std_residual_minus_true"] > 1.1 * s["std_residual_minus_loads"]


@pytest.mark.parametrize(("argv", "phrase"), [
    (["--horizons", "x"], "expected seconds"), (["--horizons", "0.25"], "multiple of 0.1"),
    (["--cruise", "9"], "(0, 6] m/s"),
    (["--calm", "--no-waves"], "not allowed with argument --calm"),
    (["--nav", "gps"], "invalid choice")])
def test_the_loop_command_refuses_bad_arguments(argv, phrase, capsys):
    with pytest.raises(SystemExit) as e:
        loop.main(argv)
    assert e.value.code == 2
    assert phrase in capsys.readouterr().err


def test_the_ridge_tames_a_fit_that_extrapolates_a_change_of_regime():
    # a smooth series that jumps to another frequency and amplitude: unregularised, the
    # nearly collinear taps give wild forecasts across the change; with the ridge they stay sane
    t = np.arange(4000) * 0.1
    y = np.where(t < 200.0, np.sin(2 * math.pi * t / 6.0), 3.0 * np.sin(2 * math.pi * t / 3.0))
    y = y + 0.01 * np.random.default_rng(2).standard_normal(t.size)
    kw = {"dt_s": 0.1, "horizon_s": 2.0, "history_s": 3.0, "tap_s": 0.1, "window_s": 60.0,
          "every_s": 0.5}
    plain = sliding_prediction_skill(y, [y], ridge=0.0, **kw)
    tamed = sliding_prediction_skill(y, [y], **kw)
    assert tamed > plain
    assert tamed > 0.5
    with pytest.raises(ValueError, match="ridge"):
        sliding_prediction_skill(y, [y], ridge=-1.0, **kw)


def test_the_loop_in_calm_water_has_no_load_and_still_a_residual(tmp_path):
    """--calm: no waves, so the true load is zero, and what the residual still holds is not the
    sea (the estimate's noise, the model's error)."""
    rec = loop.record(1, 3.0, [1.0], tmp_path, sim_limit_s=30.0, calm=True)
    rows = rec["rows"]
    assert np.abs(rows[:, 4:]).max() == 0.0
    assert (rows[:, 1:4].std(axis=0) > 1e-3).all()
    assert rows[:, 3].std() > 0.03  # yaw: the estimate's noise (0.07 rad/s² over a mission)


def test_on_the_truth_in_calm_water_the_controllers_model_is_the_plants(tmp_path):
    """--calm --nav truth: no sea, no current, no wind and no estimate, so the residual is the
    model's error alone, which is small: the calm-water residual on the filter is its noise."""
    rows = loop.record(1, 3.0, [1.0], tmp_path, sim_limit_s=30.0, calm=True, nav="truth")["rows"]
    assert rows.shape[0] > 200
    assert np.abs(rows[:, 4:]).max() == 0.0  # neither waves nor current nor wind
    sd = rows[:, 1:4].std(axis=0)
    assert (sd < 0.01).all(), sd  # 0.002 / 0.006 / 0.003 over a whole mission


def test_without_waves_on_the_truth_the_residual_is_the_currents_moment(tmp_path):
    """--no-waves --nav truth: no wave load, and the yaw residual is still large. It is the
    current's Munk moment (m11 − m22) u v_c, which the controller's ground-velocity model does
    not have: up to 0.36 rad/s² for 0.5 m/s across the hull at 3 m/s."""
    rows = loop.record(1, 3.0, [1.0], tmp_path, sim_limit_s=40.0, no_waves=True,
                       nav="truth")["rows"]
    assert np.abs(rows[:, 4:7]).max() == 0.0
    r, flow_r = rows[:, 3], rows[:, -1]
    assert np.abs(r).max() > 0.15
    assert np.abs(r).max() < 0.4  # no more than the moment a 0.5 m/s current can make
    # and it is the plant's current-and-wind yaw load, to a few thousandths (0.004 rad/s²)
    assert np.abs(r - flow_r).std() < 0.01
    assert np.corrcoef(r, flow_r)[0, 1] > 0.99


def test_the_recorded_residual_is_the_one_the_controller_low_passes(tmp_path, monkeypatch):
    """The loop's residual is the RDO-MPC's own: low-passed with the controller's time constant
    from zero, it is the controller's ``_inc_resid`` (its u, v, r rows) after every period."""
    seen: dict[float, np.ndarray] = {}
    ids, consts = set(), set()
    inner = rdo.RdoMpcController.step

    def spy(self, t_s, state, reference, applied_prev):
        out = inner(self, t_s, state, reference, applied_prev)
        ids.add(id(self))
        consts.add((self.period_s, self.cs.increment_residual_time_constant_s))
        seen[round(t_s, 6)] = self._inc_resid[3:].copy()
        return out

    monkeypatch.setattr(rdo.RdoMpcController, "step", spy)
    rows = loop.record(1, 3.0, [1.0], tmp_path, sim_limit_s=20.0)["rows"]
    assert len(ids) == 1 and len(consts) == 1  # one controller ran
    ((ts, tau),) = consts
    a_r = ts / (tau + ts)
    lp = np.zeros(3)
    for row in rows:
        lp = lp + a_r * (row[1:4] * ts - lp)
        np.testing.assert_allclose(lp, seen[round(row[0], 6)], rtol=1e-9, atol=1e-12)
    assert np.abs(lp).max() > 1e-4  # not all zero


@pytest.mark.parametrize(("argv", "phrase"), [
    (["--headings", "x"], "--headings 'x': expected comma-separated numbers"),
    (["--histories", "2,,6"], "--histories '2,,6': expected comma-separated numbers"),
    (["--speed", "-1"], "speed_m_s = -1.0: must be a finite number >= 0"),
    (["--horizons", "0.3"], "horizon_s = 0.3: must be a positive whole number"),
    (["--duration", "5"], "need at least 64 samples")])
def test_the_command_refuses_bad_arguments_and_says_why(argv, phrase, capsys):
    with pytest.raises(SystemExit) as e:
        main(["--seeds", "1", "--headings", "30", "--histories", "2", "--duration", "300",
              *argv])
    assert e.value.code == 2
    assert phrase in capsys.readouterr().err
