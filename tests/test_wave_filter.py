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


def _amplitude(t_s: np.ndarray, x: np.ndarray, period_s: float) -> float:
    """Amplitude of ``x`` at ``period_s`` (Hann-windowed single-bin DFT, mean removed)."""
    w = np.hanning(len(x))
    z = np.sum(w * (x - x.mean()) * np.exp(-2j * np.pi * t_s / period_s))
    return float(2 * abs(z) / np.sum(w))


def test_rdo_mpc_with_the_notch_filters_the_feedback(cfg, monkeypatch):
    """rdo-mpc with the feedback notch (T_p = 3 s, Q = 1; the measured option, off by default)
    over 20 s of Test 1 in waves (T_p = 3 s):

    * the (u, v, r) the MPC is fed are exactly the notch of the measured (u, v, r) — an
      independent NotchWaveFilter run on the recorded measurements, within 1e-9;
    * in the loop, the yaw rate fed back carries at most 30 % of the measured yaw rate's
      amplitude at the wave period (measured: 16 %), so the filter acts on the real signal;
    * the boat stays on track within the actuator limits.
    """
    from autopilot.control.mpc import IncrementalMpc
    from autopilot.control.params import load_controller_config
    from autopilot.control.rdo_mpc import RdoMpcController
    from sitl.scenarios import run_scenario

    cc = load_controller_config()
    comp = cc.ours.composite.model_copy(update={"wave_notch_period_s": 3.0,
                                                "wave_notch_quality": 1.0})
    ours = cc.ours.model_copy(update={"composite": comp})
    cc = cc.model_copy(update={"ours": ours})
    measured, fed = [], []
    real_step, real_solve = RdoMpcController.step, IncrementalMpc.solve

    def recording_step(self, t_s, state, *args, **kw):
        measured.append((t_s, state.u_m_s, state.v_m_s, state.r_rad_s))
        return real_step(self, t_s, state, *args, **kw)

    def recording_solve(self, x, *args, **kw):
        fed.append(np.array(x[3:6]))
        return real_solve(self, x, *args, **kw)

    monkeypatch.setattr(RdoMpcController, "step", recording_step)
    monkeypatch.setattr(IncrementalMpc, "solve", recording_solve)
    res = run_scenario(cfg, "test1", "rdo-mpc", seed=1, duration_s=20.0, controller_cfg=cc)
    monkeypatch.undo()
    assert not res.metrics["lost_track"]
    assert res.metrics["actuator_violations"] == {"magnitude": 0, "rate": 0}
    m, f = np.array(measured), np.array(fed)
    assert len(m) == len(f) == 200
    notch = NotchWaveFilter(0.1, 3.0, 1.0, 3)
    expected = np.array([notch.step(row) for row in m[:, 1:]])
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-9)
    t = m[:, 0]
    tail = t >= 5.0
    wave_meas = _amplitude(t[tail], m[tail, 3], 3.0)
    wave_fed = _amplitude(t[tail], f[tail, 2], 3.0)
    assert wave_meas > 0.02, f"no wave motion to filter: {wave_meas:.4f} rad/s"
    assert wave_fed <= 0.3 * wave_meas, (wave_fed, wave_meas)
