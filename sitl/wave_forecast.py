"""The waves' true future loads as a forecast for the MPC: an oracle, for diagnosis only.

The RDO-MPC's incremental model holds today's disturbance over its 6 s horizon. In following
seas at 3 m/s the waves' yaw moment turns within that horizon (docs/guidance.md, "Why 3 m/s in
the sea is hard"). :class:`WaveLoadForecast` hands the MPC what no boat can know: the SITL
plant's own wave loads (first order and drift) at the horizon's times, evaluated where the
hull would be if it held its present heading and velocity over ground, divided by the MPC
hull's m11, m22, m33. So ``usv-demo --inprocess --wave-preview`` measures the most a perfect
wave predictor could give this controller (docs/guidance.md, "The waves known in advance").

It reads the plant, so it exists only in the in-process lockstep run, never in the product.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.vessel import HullParams
from sitl.plant import Plant


class WaveLoadForecast:
    """``forecast(t_s, times_s)`` → (len(times_s), 3) wave accelerations (u̇, v̇, ṙ).

    ``times_s`` are on the controller's clock; they are taken relative to ``t_s`` and applied
    from the plant's present time, so a lockstep run's small clock offset does not matter.
    Zero with the waves off.
    """

    def __init__(self, plant: Plant, hull: HullParams) -> None:
        self._plant = plant
        self._inv_m = np.array([1.0 / hull.m11, 1.0 / hull.m22, 1.0 / hull.m33])

    def __call__(self, t_s: float, times_s: np.ndarray) -> np.ndarray:
        times = np.asarray(times_s, dtype=float)
        if times.ndim != 1 or not np.isfinite(times).all() or not math.isfinite(t_s):
            raise ValueError(f"times_s must be a 1-D array of finite times (s), t_s finite; "
                             f"got shape {times.shape}, t_s {t_s!r}")
        plant = self._plant
        env = plant.environment
        out = np.zeros((times.size, 3))
        if not env.waves_on:
            return out
        st = plant.state
        c, s = math.cos(st.psi_rad), math.sin(st.psi_rad)
        vn = st.u_m_s * c - st.v_m_s * s
        ve = st.u_m_s * s + st.v_m_s * c
        for i, dt in enumerate(times - t_s):
            w = env.wave_forces(st.t_s + dt, st.x_m + vn * dt, st.y_m + ve * dt, st.psi_rad)
            out[i] = (w[0] + w[3], w[1] + w[4], w[2] + w[5])
        return out * self._inv_m
