"""The notch wave filter on the feedback (autopilot/control/wave_filter.py)."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control.wave_filter import NotchWaveFilter


def test_notch_passes_dc_and_removes_the_peak_wave_frequency():
    """Unit gain at DC within 1e-9; a sinusoid at the notch period is attenuated to < 2 % of
    its amplitude after 60 s; one at 10 × the period passes within 10 %."""
    ts, tp = 0.1, 3.0
    f = NotchWaveFilter(ts, tp, 1.0, 1)
    h = f.frequency_response(np.array([0.0, 2 * np.pi / tp]))
    assert abs(h[0] - 1.0) < 1e-9
    assert abs(h[1]) < 1e-6
    t = np.arange(0.0, 120.0, ts)
    for period, lo, hi in ((tp, 0.0, 0.02), (10 * tp, 0.9, 1.1)):
        f = NotchWaveFilter(ts, tp, 1.0, 1)
        x = np.sin(2 * np.pi * t / period)
        y = np.array([f.step(np.array([v]))[0] for v in x])
        tail = t >= 60.0
        ratio = np.max(np.abs(y[tail])) / np.max(np.abs(x[tail]))
        assert lo <= ratio <= hi, (period, ratio)


def test_notch_starts_in_steady_state_per_channel():
    f = NotchWaveFilter(0.1, 3.0, 1.0, 3)
    x0 = np.array([1.5, -2.0, 0.25])
    for _ in range(20):
        np.testing.assert_allclose(f.step(x0), x0, atol=1e-12)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((0.0, 3.0, 1.0, 1), "period_s"),
        ((0.1, 0.15, 1.0, 1), "Nyquist"),
        ((0.1, float("nan"), 1.0, 1), "peak_period_s"),
        ((0.1, 3.0, 0.0, 1), "quality"),
        ((0.1, 3.0, 1.0, 0), "channels"),
    ],
)
def test_notch_rejects_bad_settings(args, match):
    with pytest.raises(ValueError, match=match):
        NotchWaveFilter(*args)


def test_rdo_mpc_with_the_notch_runs_and_filters_the_feedback(cfg):
    """rdo-mpc with the feedback notch enabled (the measured option, off by default) completes
    20 s of Test 1 in waves without losing track or breaking an actuator limit."""
    from autopilot.control.params import load_controller_config
    from sitl.scenarios import run_scenario

    cc = load_controller_config()
    comp = cc.ours.composite.model_copy(update={"wave_notch_period_s": 3.0,
                                                "wave_notch_quality": 1.0})
    ours = cc.ours.model_copy(update={"composite": comp})
    cc = cc.model_copy(update={"ours": ours})
    res = run_scenario(cfg, "test1", "rdo-mpc", seed=1, duration_s=20.0, controller_cfg=cc)
    assert not res.metrics["lost_track"]
    assert res.metrics["actuator_violations"] == {"magnitude": 0, "rate": 0}
    plain = run_scenario(cfg, "test1", "rdo-mpc", seed=1, duration_s=20.0)
    assert res.metrics["cumulative_cost"] != plain.metrics["cumulative_cost"]
