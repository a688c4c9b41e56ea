"""Wave filter on the feedback: a notch at the peak wave frequency, per channel.

First-order wave forces move a small boat at the wave frequency (here T_p ≈ 3 s, ω ≈ 2 rad/s)
with amplitudes the thrusters cannot follow (the yaw-rate limit is 5 kN·m/s). A controller that
feeds that motion back spends its rate budget chasing it. The classical remedy (Fossen 2021,
§11.3 "wave filtering") is to remove the wave-frequency part from the measurements before
feedback; this is the simplest form of it: a second-order IIR notch (scipy.signal.iirnotch)
centred on the peak wave frequency, unit gain at DC, run per channel in transposed direct form
II. Its phase lag below the notch is small, so the slow loop keeps its margin.

The notch is a pure function of its input sequence; ``step`` takes the sample and returns the
filtered one. It starts in steady state on the first sample (no transient).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal


class NotchWaveFilter:
    def __init__(self, period_s: float, peak_period_s: float, quality: float, channels: int):
        if not (period_s > 0.0 and math.isfinite(period_s)):
            raise ValueError(f"period_s must be positive and finite, got {period_s!r}")
        nyquist_period_s = 2.0 * period_s
        if not (peak_period_s > nyquist_period_s and math.isfinite(peak_period_s)):
            raise ValueError(
                f"peak_period_s must be finite and above the Nyquist period "
                f"2 × {period_s} s, got {peak_period_s!r}"
            )
        if not (quality > 0.0 and math.isfinite(quality)):
            raise ValueError(f"quality must be positive and finite, got {quality!r}")
        if channels < 1:
            raise ValueError(f"channels must be >= 1, got {channels}")
        b, a = scipy.signal.iirnotch(1.0 / peak_period_s, quality, fs=1.0 / period_s)
        self._period_s = float(period_s)
        self._b = b / a[0]
        self._a = a / a[0]
        self._zi_unit = scipy.signal.lfilter_zi(self._b, self._a)  # steady state for input 1
        self._z: np.ndarray | None = None  # (2, channels)

    def step(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._z is None:
            self._z = np.outer(self._zi_unit, x)
        b, a, z = self._b, self._a, self._z
        y = b[0] * x + z[0]
        z[0] = b[1] * x - a[1] * y + z[1]
        z[1] = b[2] * x - a[2] * y
        return y

    def frequency_response(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """Complex gain at the given angular frequencies (for docs and tests)."""
        w = np.asarray(omega_rad_s, dtype=float) * self._period_s
        _, h = scipy.signal.freqz(self._b, self._a, worN=w)
        return h
