"""Environmental loads on the Explorer: current, wind and JONSWAP waves (Eqs. 12–15).

    τ_env = τ_current + τ_wind + τ_wave                                   (Eq. 12)

Sign and angle conventions (NED, body axes as in :mod:`autopilot.vessel`):

* Current: the hull's own hydrodynamics act on the velocity relative to the water,
  ν_r = ν − ν_c (Fossen 2021, §10.3, irrotational current constant in NED; the load is
  :func:`autopilot.vessel.current_load`, applied by the plant with its own, possibly perturbed,
  hull). A hull drifting with the water feels no current at all, and in a beam current at rest
  the load is the hull's cross-flow drag. The paper's Eq. 13 (½ρ C A |V_rc|² patterns added to
  a hull whose damping acts on the ground velocity) is not used: whatever still-water part is
  subtracted, it charges a hull moving with the water: the form used before (F(w) − F(−ν))
  put a 6.8 kN side force and a 3.7 kN·m yaw moment on a hull crabbing at 5 m/s with zero
  sideslip relative to a 0.5 m/s beam current, where the physical load is zero
  (docs/vessel.md, "Current").

* Wind (Eq. 14) acts through the *relative* air flow w = V_wind,body − [u, v], the velocity of
  the air seen from the hull; γ = atan2(w_y, w_x) is the angle of that flow to the bow
  ("flowing towards"). With K = ½ ρ_a C A the paper's patterns become

      X = K_x |w|² cos γ = K_x |w| w_x
      Y = K_y |w|² sin γ = K_y |w| w_y
      N = −K_n L |w|² sin 2γ = −2 K_n L w_x w_y

  The yaw moment turns the hull broadside to the relative flow, as Fossen's (2011, §8.1) wind
  moment does; the paper lost its signs, so C_N is stored positive and the sign is here. The
  still-air drag of moving at ν belongs to the hull's identified damping (Table 1), so only the
  change the wind makes is applied: τ_wind = F(w) − F(−[u, v]), zero in still air.

* Waves (Eq. 15): a JONSWAP spectrum (H_s, T_p, γ) is split into N equal frequency bins with one
  component per bin at a seeded random frequency inside the bin (so the record never repeats)
  and a seeded random phase; each amplitude carries the exact energy of its bin. Component i
  has phase θ_i = ω_i t − k_i s + φ_i, with k_i = ω_i²/g (deep water) and s the position along
  the propagation direction, so the encounter frequency follows from the hull's motion.
  β is the propagation direction relative to the bow.

  First-order (wave-frequency) forces use the Froude–Krylov force transfer functions of a box
  of the hull's L × B × draft (surge for head seas, sway for beam seas, yaw at 45°), times a
  per-DOF scale from the config, in the patterns cos β, sin β, sin 2β:

      X1 = −cos β Σ c_x(ω_i) a_i sin θ_i,  Y1 = −sin β Σ c_y(ω_i) a_i sin θ_i,
      N1 = sin 2β Σ c_n(ω_i) a_i cos θ_i

  The slowly varying second-order drift uses Newman's approximation with a frequency-independent
  drift coefficient D per DOF: F_d = D |Σ a_i e^{iθ_i}|² (pattern cos β, sin β, sin 2β), whose
  mean is D Σ a_i² = D H_s²/8.

* The slow part of τ_env — what an observer can and should estimate — is current + wind (mean and
  gusts) + wave drift; the first-order wave part is reported separately.

Randomness: one :class:`numpy.random.SeedSequence` per environment, spawned into independent
streams for waves, current and wind, so switching one component off does not change the
realisation of the others. The slow processes (current speed/direction, wind gusts) are exact
first-order Gauss–Markov processes, started from their stationary distribution and updated every
0.1 s of the plant's internal-step grid (their time constants are ≥ 10 s). Everything is tied to
that grid, so a run does not depend on how the caller groups its steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.config import EnvironmentConfig, VesselConfig
from autopilot.vessel import HullParams, current_load

# JONSWAP peak-width parameters (Hasselmann et al. 1973).
_SIGMA_LOW = 0.07
_SIGMA_HIGH = 0.09
# Normals are drawn in blocks: one call per block keeps the per-step cost to a list index.
_NORMAL_BLOCK = 4096


def jonswap_spectrum(
    omega_rad_s: np.ndarray, hs_m: float, tp_s: float, gamma: float
) -> np.ndarray:
    """JONSWAP wave spectrum S(ω) in m²·s/rad, normalised so that ∫₀^∞ S dω = H_s²/16.

    S(ω) ∝ ω⁻⁵ exp(−1.25 (ω_p/ω)⁴) γ^exp(−(ω−ω_p)²/(2σ²ω_p²)), σ = 0.07 below the peak and
    0.09 above it. The shape is normalised numerically (the Pierson–Moskowitz α of the textbook
    formula is replaced by the exact constant for the given H_s), so the spectrum has the
    requested significant wave height for any γ.

    Parameters
    ----------
    omega_rad_s : array of angular frequencies (> 0).
    hs_m : significant wave height H_s (≥ 0).
    tp_s : peak period T_p (> 0).
    gamma : peak-enhancement factor (≥ 1; 3.3 is the JONSWAP mean, 1 gives Pierson–Moskowitz).
    """
    if not (math.isfinite(hs_m) and hs_m >= 0.0):
        raise ValueError(f"hs_m must be a finite number >= 0, got {hs_m!r}")
    if not (math.isfinite(tp_s) and tp_s > 0.0):
        raise ValueError(f"tp_s must be a finite number > 0, got {tp_s!r}")
    if not (math.isfinite(gamma) and gamma >= 1.0):
        raise ValueError(f"gamma must be a finite number >= 1, got {gamma!r}")
    w = np.asarray(omega_rad_s, dtype=float)
    if np.any(~np.isfinite(w)) or np.any(w <= 0.0):
        raise ValueError("omega_rad_s must hold finite frequencies > 0")
    wp = 2.0 * math.pi / tp_s
    return _jonswap_shape(w, wp, gamma) * (hs_m * hs_m / 16.0) / _jonswap_shape_area(wp, gamma)


def _jonswap_shape(w: np.ndarray, wp: float, gamma: float) -> np.ndarray:
    sigma = np.where(w <= wp, _SIGMA_LOW, _SIGMA_HIGH)
    peak = np.exp(-((w - wp) ** 2) / (2.0 * sigma**2 * wp * wp))
    return w**-5.0 * np.exp(-1.25 * (wp / w) ** 4) * gamma**peak


def _jonswap_shape_area(wp: float, gamma: float) -> float:
    # The shape is negligible below 0.3 ω_p (exp(−1.25/0.3⁴) ≈ e⁻¹⁵⁴) and its ω⁻⁵ tail above
    # 40 ω_p holds < 1e-6 of the area; a dense grid integrates it to ~1e-9.
    w = np.linspace(0.3 * wp, 40.0 * wp, 400_001)
    return float(np.trapezoid(_jonswap_shape(w, wp, gamma), w))


def froude_krylov_box(
    omega_rad_s: np.ndarray, length_m: float, beam_m: float, draft_m: float,
    rho_kg_m3: float, g_m_s2: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Froude–Krylov force amplitudes per metre of wave amplitude on a box, deep water.

    Returns (c_x in N/m for head/following seas, c_y in N/m for beam seas, c_n in N·m/m for
    waves at 45° to the bow; c_n keeps its sign). The undisturbed pressure ρ g a e^{kz} is
    integrated over the box's ends (surge) and sides (sway, yaw):

        c_x = 2 ρ g B (1 − e^{−kd}) sin(kL/2) / k
        c_y = 2 ρ g L (1 − e^{−kd}) sin(kB/2) / k
        c_n = 4 ρ g (1 − e^{−kd}) sin(kB sinβ/2) / k · [sin(κL/2)/κ² − (L/2) cos(κL/2)/κ],
              κ = k cos β, β = 45°

    The sin(kL/2)/k factors are the cancellation of pressure along a hull not short against the
    wavelength; diffraction is left to the per-DOF scale in the config.
    """
    k = np.asarray(omega_rad_s, dtype=float) ** 2 / g_m_s2
    depth = 1.0 - np.exp(-k * draft_m)
    c_x = 2.0 * rho_kg_m3 * g_m_s2 * beam_m * depth * np.abs(np.sin(k * length_m / 2.0)) / k
    c_y = 2.0 * rho_kg_m3 * g_m_s2 * length_m * depth * np.abs(np.sin(k * beam_m / 2.0)) / k
    b = math.pi / 4.0
    kap = k * math.cos(b)
    lever = np.sin(kap * length_m / 2.0) / kap**2 - (length_m / 2.0) * np.cos(
        kap * length_m / 2.0
    ) / kap
    c_n = 4.0 * rho_kg_m3 * g_m_s2 * depth / k * np.sin(k * beam_m * math.sin(b) / 2.0) * lever
    return c_x, c_y, c_n


def relative_flow_load(
    k_x: float, k_y: float, k_nl: float, flow_n: float, flow_e: float,
    cpsi: float, spsi: float, u: float, v: float,
) -> tuple[float, float, float]:
    """Eq. 14 load of the wind on a moving hull, less its still-air part.

    F(w) = (k_x |w| w_x, k_y |w| w_y, −2 k_nl w_x w_y) with w the flow velocity relative to the
    hull in body axes (k = ½ ρ C A, k_nl = ½ ρ C_N A L); returns F(w) − F(−[u, v]), which is
    zero for a still flow. ``flow_n``, ``flow_e`` is the flow velocity in NED, (cos ψ, sin ψ)
    the heading, (u, v) the hull's body velocity.
    """
    wx = flow_n * cpsi + flow_e * spsi - u
    wy = -flow_n * spsi + flow_e * cpsi - v
    w = math.sqrt(wx * wx + wy * wy)
    w0 = math.sqrt(u * u + v * v)
    return (k_x * (w * wx + w0 * u), k_y * (w * wy + w0 * v), -2.0 * k_nl * (wx * wy - u * v))


@dataclass(frozen=True, slots=True)
class EnvironmentToggles:
    """Switch environment components on or off (ANDed with each section's ``enabled``)."""

    current: bool = True
    wind: bool = True
    waves: bool = True

    @classmethod
    def none(cls) -> EnvironmentToggles:
        """Calm water: every component off."""
        return cls(current=False, wind=False, waves=False)


@dataclass(frozen=True, slots=True)
class EnvForces:
    """Environmental loads at one instant, body axes, each (X_N, Y_N, N_Nm)."""

    t_s: float
    current_N: tuple[float, float, float]
    wind_N: tuple[float, float, float]
    wave_first_order_N: tuple[float, float, float]
    wave_drift_N: tuple[float, float, float]

    @property
    def total_N(self) -> np.ndarray:
        """τ_env = current + wind + waves (first order + drift)."""
        return (np.array(self.current_N) + self.wind_N + np.array(self.wave_first_order_N)
                + self.wave_drift_N)

    @property
    def slow_N(self) -> np.ndarray:
        """Slowly varying part: current + wind (mean + gust) + wave drift."""
        return np.array(self.current_N) + self.wind_N + np.array(self.wave_drift_N)


class _GaussMarkov:
    """x_{k+1} = a x_k + σ √(1 − a²) w_k, the exact discretisation of a first-order
    Gauss–Markov process with stationary standard deviation σ and time constant T."""

    __slots__ = ("_a", "_b", "_i", "_normals", "_rng", "value")

    def __init__(self, rng: np.random.Generator, sigma: float, time_constant_s: float,
                 step_s: float) -> None:
        self._rng = rng
        self._a = math.exp(-step_s / time_constant_s)
        self._b = sigma * math.sqrt(1.0 - self._a * self._a)
        self.value = sigma * float(rng.standard_normal())
        self._normals: list[float] = []
        self._i = 0

    def step(self) -> float:
        if self._i >= len(self._normals):
            self._normals = self._rng.standard_normal(_NORMAL_BLOCK).tolist()
            self._i = 0
        self.value = self._a * self.value + self._b * self._normals[self._i]
        self._i += 1
        return self.value


class Environment:
    """Current, wind and waves acting on one hull, seeded and deterministic.

    The plant calls :meth:`advance` once per internal step (it steps the slow random processes)
    and then :meth:`wave_forces` inside that step, and reads :attr:`flow_velocities_ned_m_s`
    and :attr:`wind_coefficients` for the plant's current and wind loads. :meth:`sample` gives
    the separate components at one instant for tests and plots.

    Parameters
    ----------
    cfg : the ``environment`` config section.
    vessel : the ``vessel`` config section (L, B, draft for the force models).
    seed : seed of every random part (wave phases and frequencies, current drift, gusts).
    step_s : the step at which :meth:`advance` is called (the plant's internal step).
    toggles : components to switch off in addition to the config's ``enabled`` flags.
    """

    def __init__(
        self,
        cfg: EnvironmentConfig,
        vessel: VesselConfig,
        *,
        seed: int,
        step_s: float,
        toggles: EnvironmentToggles | None = None,
    ) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        if not (isinstance(step_s, float | int) and math.isfinite(step_s) and step_s > 0.0):
            raise ValueError(f"step_s must be a finite number > 0, got {step_s!r}")
        toggles = toggles if toggles is not None else EnvironmentToggles()
        self.cfg = cfg
        self.seed = int(seed)
        self.step_s = float(step_s)
        self.current_on = bool(cfg.current.enabled and toggles.current)
        self.wind_on = bool(cfg.wind.enabled and toggles.wind)
        self.waves_on = bool(cfg.waves.enabled and toggles.waves)
        self._hold_steps = max(1, round(0.1 / self.step_s))
        self._hold_count = 0
        #: period at which the slow processes are updated (a whole number of steps)
        self.slow_period_s = self._hold_steps * self.step_s
        rng_waves, rng_current, rng_wind = (
            np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(3)
        )
        length = vessel.length_m
        self._length = length

        # --- current: its velocity only; the load comes from the hull's own hydrodynamics in
        # relative velocity (autopilot.vessel.current_load; the plant applies it with its hull)
        c = cfg.current
        rho_w = cfg.water_density_kg_m3
        self._hull = HullParams.from_config(vessel)  # nominal hull, for :meth:`sample` only
        self._cur_speed0 = c.speed_m_s
        self._cur_dir0 = math.radians(c.direction_deg)  # flowing towards
        self._cur_dspeed = _GaussMarkov(rng_current, c.speed_variation_m_s,
                                        c.variation_time_constant_s, self.slow_period_s)
        self._cur_ddir = _GaussMarkov(rng_current, math.radians(c.direction_variation_deg),
                                      c.variation_time_constant_s, self.slow_period_s)

        # --- wind (Eq. 14), air flowing towards direction_deg + 180°.
        wd = cfg.wind
        rho_a = cfg.air_density_kg_m3
        self._kw_x = 0.5 * rho_a * wd.coeff_x * wd.frontal_area_m2
        self._kw_y = 0.5 * rho_a * wd.coeff_y * wd.lateral_area_m2
        self._kw_n = 0.5 * rho_a * wd.coeff_n * wd.lateral_area_m2 * length
        self._wind_mean = wd.mean_speed_m_s
        self._wind_to = math.radians(wd.direction_deg) + math.pi
        self._gust = _GaussMarkov(rng_wind, wd.gust_std_m_s, wd.gust_time_constant_s,
                                  self.slow_period_s)

        # --- waves (Eq. 15)
        wv = cfg.waves
        g = cfg.gravity_m_s2
        n = wv.n_components
        edges = np.linspace(wv.omega_min_rad_s, wv.omega_max_rad_s, n + 1)
        jitter = rng_waves.uniform(0.0, 1.0, n)
        phase = rng_waves.uniform(0.0, 2.0 * math.pi, n)
        self.wave_omega_rad_s = edges[:-1] + jitter * np.diff(edges)
        self.wave_phase_rad = phase
        # Exact energy of each bin (fine quadrature), so Σ a²/2 is the band's share of H_s²/16.
        fine = np.linspace(wv.omega_min_rad_s, wv.omega_max_rad_s, 200 * n + 1)
        s_fine = jonswap_spectrum(fine, wv.significant_height_m, wv.peak_period_s, wv.gamma)
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (s_fine[1:] + s_fine[:-1]) * np.diff(fine))))
        bin_energy = np.diff(cum[:: 200])
        self.wave_amplitude_m = np.sqrt(2.0 * bin_energy)
        self.wave_number_rad_m = self.wave_omega_rad_s**2 / g
        c_x, c_y, c_n = froude_krylov_box(self.wave_omega_rad_s, length, vessel.beam_m,
                                          vessel.draft_m, rho_w, g)
        a = self.wave_amplitude_m
        # Rows of the one complex mat-vec per step: Re(W z) and Im(W z), z = e^{iθ}.
        self._wave_w = np.vstack(
            [c_x * wv.first_order_scale_x * a, c_y * wv.first_order_scale_y * a,
             c_n * wv.first_order_scale_n * a, a]
        )
        # θ = [φ, ω, −k] · [1, t, s] as one (N×3)·3 product.
        self._wave_theta = np.column_stack(
            [self.wave_phase_rad, self.wave_omega_rad_s, -self.wave_number_rad_m]
        )
        self._wave_chi = math.radians(wv.direction_deg) + math.pi  # propagation direction
        self._wave_cchi = math.cos(self._wave_chi)
        self._wave_schi = math.sin(self._wave_chi)
        self._drift = (wv.mean_drift_coeff_x_N_m2, wv.mean_drift_coeff_y_N_m2,
                       wv.mean_drift_coeff_n_Nm_m2)
        # Block evaluation for the plant (wave_forces_step): one sin over [θ, θ + π/2] gives
        # sin θ and cos θ; one mat-mul gives the five sums and their derivatives along s.
        om, kk = self.wave_omega_rad_s, self.wave_number_rad_m
        self._blk_p = np.array([np.concatenate([phase, phase + 0.5 * math.pi]),
                                np.concatenate([om, om]), np.concatenate([kk, kk])])
        wfx, wfy, wfn = self._wave_w[0], self._wave_w[1], self._wave_w[2]
        z = np.zeros(n)
        rows = [  # over [sin θ | cos θ]: Fx, Fy, Fn, C, S, then d/ds of each (dθ/ds = −k)
            (wfx, z), (wfy, z), (z, wfn), (z, a), (a, z),
            (z, -wfx * kk), (z, -wfy * kk), (wfn * kk, z), (a * kk, z), (z, -a * kk),
        ]
        self._blk_w = np.array([np.concatenate(r) for r in rows]).T.copy()
        #: internal steps per wave block (0.1 s for the default step)
        self.wave_block_steps = max(1, round(0.1 / self.step_s))
        self._blk_j = np.column_stack([np.ones(self.wave_block_steps),
                                       np.arange(self.wave_block_steps, dtype=float)])
        self._blk_start = self._blk_end = -1
        self._blk_rows: list[list[float]] = []
        self._blk_s: list[float] = []
        self._update_flow()

    # ------------------------------------------------------------------ slow processes
    def advance(self) -> None:
        """Advance the slow random processes by one ``step_s``.

        The Gauss–Markov processes are updated every ``slow_period_s`` (0.1 s for the default
        0.01 s step, held in between): their time constants are ≥ 10 s, and updating them at
        every internal step would cost more than the rest of the step's environment.
        """
        self._hold_count += 1
        if self._hold_count < self._hold_steps:
            return
        self._hold_count = 0
        if self.current_on:
            self._cur_dspeed.step()
            self._cur_ddir.step()
        if self.wind_on:
            self._gust.step()
        self._update_flow()

    def _update_flow(self) -> None:
        if self.current_on:
            sp = max(0.0, self._cur_speed0 + self._cur_dspeed.value)
            d = self._cur_dir0 + self._cur_ddir.value
            self.current_speed_m_s = sp
            self.current_direction_rad = d
            self._cur_n, self._cur_e = sp * math.cos(d), sp * math.sin(d)
        else:
            self.current_speed_m_s = 0.0
            self.current_direction_rad = self._cur_dir0
            self._cur_n = self._cur_e = 0.0
        if self.wind_on:
            sp = max(0.0, self._wind_mean + self._gust.value)
            self.wind_speed_m_s = sp
            self._wind_n = sp * math.cos(self._wind_to)
            self._wind_e = sp * math.sin(self._wind_to)
        else:
            self.wind_speed_m_s = 0.0
            self._wind_n = self._wind_e = 0.0

    @property
    def current_velocity_ned_m_s(self) -> tuple[float, float]:
        """Current velocity (north, east) now."""
        return (self._cur_n, self._cur_e)

    @property
    def wind_velocity_ned_m_s(self) -> tuple[float, float]:
        """Air velocity (north, east) now — the direction the wind blows towards."""
        return (self._wind_n, self._wind_e)

    # ------------------------------------------------------------------ forces
    @property
    def flow_velocities_ned_m_s(self) -> tuple[float, float, float, float]:
        """(current north, current east, wind north, wind east) now, 0 where switched off:
        the plant reads them once per internal step."""
        return (self._cur_n, self._cur_e, self._wind_n, self._wind_e)

    @property
    def wind_coefficients(self) -> tuple[float, float, float]:
        """(K_X, K_Y, K_N L) of Eq. 14 for :func:`relative_flow_load`."""
        return (self._kw_x, self._kw_y, self._kw_n)

    def wave_forces(self, t_s: float, x_m: float, y_m: float, psi_rad: float
                    ) -> tuple[float, float, float, float, float, float]:
        """First-order and drift wave loads at time ``t_s`` for a hull at (x, y, ψ).

        Returns (X1, Y1, N1, Xd, Yd, Nd): wave-frequency part, then slowly varying drift part.
        One vectorised evaluation of the N-component sum.
        """
        if not self.waves_on:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        s = x_m * self._wave_cchi + y_m * self._wave_schi
        z = np.exp(1j * (self._wave_theta @ np.array((1.0, t_s, s))))
        fx, fy, fn, env = (self._wave_w @ z).tolist()
        beta = self._wave_chi - psi_rad
        cb, sb = math.cos(beta), math.sin(beta)
        s2b = 2.0 * sb * cb
        env2 = env.real * env.real + env.imag * env.imag  # |Σ a e^{iθ}|², Newman
        dx, dy, dn = self._drift
        return (-cb * fx.imag, -sb * fy.imag, s2b * fn.real,
                dx * cb * env2, dy * sb * env2, dn * s2b * env2)

    def wave_forces_step(self, k: int, x_m: float, y_m: float, psi_rad: float,
                         xdot_m_s: float, ydot_m_s: float
                         ) -> tuple[float, float, float, float, float, float]:
        """Wave loads for internal step ``k`` (held over its RK4 stages): the loads at the
        step's midpoint time (k + ½) step_s and the hull's midpoint position estimate
        (x, y) + ½ step_s (ẋ, ẏ), from the step-start pose and NED velocity.

        Same result as :meth:`wave_forces` at that time and place, computed in blocks: at the
        first step of each block (``wave_block_steps`` steps, aligned to the step grid so the
        result does not depend on how the caller groups steps) the sums are evaluated for the
        whole block at positions extrapolated along a straight track, together with their
        derivatives along the propagation direction; each step then corrects to first order for
        the actual position. The neglected term is ½ (k δs)², δs the distance between the hull
        and the straight track within 0.1 s (a few mm: < 1e-4 of the load).
        """
        if not self.waves_on:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        h = self.step_s
        sdot = xdot_m_s * self._wave_cchi + ydot_m_s * self._wave_schi
        s_mid = x_m * self._wave_cchi + y_m * self._wave_schi + 0.5 * h * sdot
        if not (self._blk_start <= k < self._blk_end):
            b = self.wave_block_steps
            end = k - k % b + b
            m = end - k
            # θ_j = θ(t_k, s_k) + j (ω h − k ṡ h) along the straight track: two mat-muls.
            ends = np.array(((1.0, (k + 0.5) * h, -s_mid), (0.0, h, -sdot * h)))
            theta = self._blk_j[:m] @ (ends @ self._blk_p)
            np.sin(theta, out=theta)
            self._blk_rows = (theta @ self._blk_w).tolist()
            self._blk_s = [s_mid + sdot * h * j for j in range(m)]
            self._blk_start, self._blk_end = k, end
        j = k - self._blk_start
        row = self._blk_rows[j]
        ds = s_mid - self._blk_s[j]
        beta = self._wave_chi - psi_rad
        cb, sb = math.cos(beta), math.sin(beta)
        s2b = 2.0 * sb * cb
        cc = row[3] + ds * row[8]
        ss = row[4] + ds * row[9]
        env2 = cc * cc + ss * ss
        dx, dy, dn = self._drift
        return (-cb * (row[0] + ds * row[5]), -sb * (row[1] + ds * row[6]),
                s2b * (row[2] + ds * row[7]), dx * cb * env2, dy * sb * env2, dn * s2b * env2)

    def sample(self, t_s: float, eta: np.ndarray, nu: np.ndarray) -> EnvForces:
        """Every component separately for a hull at pose ``eta`` and velocity ``nu`` now."""
        x, y, psi = (float(q) for q in eta)
        u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
        c, sn = math.cos(psi), math.sin(psi)
        zero = (0.0, 0.0, 0.0)
        cn, ce = self._cur_n, self._cur_e
        cur = current_load(self._hull, cn * c + ce * sn, ce * c - cn * sn, u, v, r) \
            if self.current_on else zero
        wind = relative_flow_load(self._kw_x, self._kw_y, self._kw_n, self._wind_n,
                                  self._wind_e, c, sn, u, v) if self.wind_on else zero
        w = self.wave_forces(t_s, x, y, psi)
        return EnvForces(t_s=float(t_s), current_N=cur, wind_N=wind,
                         wave_first_order_N=w[:3], wave_drift_N=w[3:])

    def wave_elevation_m(self, t_s: float, x_m: float = 0.0, y_m: float = 0.0) -> float:
        """Wave elevation ζ = Σ a_i cos θ_i at a fixed point (0 when waves are off)."""
        if not self.waves_on:
            return 0.0
        s = x_m * self._wave_cchi + y_m * self._wave_schi
        theta = self._wave_theta @ np.array((1.0, t_s, s))
        return float(self.wave_amplitude_m @ np.cos(theta))


def force_statistics(cfg: EnvironmentConfig, vessel: VesselConfig, *, seed: int = 1,
                     duration_s: float = 1800.0, dt_s: float = 0.05,
                     speed_m_s: float = 0.0) -> list[dict]:
    """RMS and mean of each load component for a hull held on a straight course at
    ``speed_m_s``, for headings relative to the waves of 180° (head), 135°, 90° (beam), 45°
    and 0° (following). Returns one row per heading (N, N, N·m)."""
    rows = []
    wave_from = math.radians(cfg.waves.direction_deg)
    for rel_deg in (180.0, 135.0, 90.0, 45.0, 0.0):
        # "relative 180°" = bow into the waves: heading = direction the waves come from
        psi = wave_from + math.radians(180.0 - rel_deg)
        env = Environment(cfg, vessel, seed=seed, step_s=dt_s)
        n = round(duration_s / dt_s)
        rec = np.empty((n, 12))
        for k in range(n):
            env.advance()
            t = k * dt_s
            eta = np.array([speed_m_s * t * math.cos(psi), speed_m_s * t * math.sin(psi), psi])
            s = env.sample(t, eta, np.array([speed_m_s, 0.0, 0.0]))
            rec[k] = (*s.current_N, *s.wind_N, *s.wave_first_order_N, *s.wave_drift_N)
        rows.append({"heading_rel_waves_deg": rel_deg,
                     "rms": np.sqrt(np.mean(rec**2, axis=0)).round(1).tolist(),
                     "mean": rec.mean(axis=0).round(1).tolist()})
    return rows


def wave_load_series(cfg: EnvironmentConfig, vessel: VesselConfig, *, speed_m_s: float,
                     heading_rel_waves_deg: float, seed: int = 1, duration_s: float = 600.0,
                     dt_s: float = 0.2, drift: bool = True) -> np.ndarray:
    """(n, 3) wave load (X N, Y N, N N·m; first order, plus the drift unless ``drift`` is
    False; body frame) every ``dt_s`` from t = 0 on a hull held on a straight course at
    ``speed_m_s`` (``heading_rel_waves_deg``: 180 = head seas, 0 = following, as
    :func:`force_statistics`). The current and the wind are off.

    Raises ``ValueError`` for a speed < 0, a non-finite heading, a duration or step ≤ 0, or
    fewer than 64 samples.
    """
    for name, v, lo in (("speed_m_s", speed_m_s, 0.0), ("duration_s", duration_s, None),
                        ("dt_s", dt_s, None)):
        ok = isinstance(v, int | float) and math.isfinite(v) and (v >= lo if lo is not None
                                                                   else v > 0.0)
        if not ok:
            raise ValueError(f"{name} = {v!r}: must be a finite number "
                             + (">= 0" if lo is not None else "> 0"))
    if not (isinstance(heading_rel_waves_deg, int | float)
            and math.isfinite(heading_rel_waves_deg)):
        raise ValueError(f"heading_rel_waves_deg = {heading_rel_waves_deg!r}: must be finite")
    n = round(duration_s / dt_s)
    if n < 64:
        raise ValueError(f"duration_s / dt_s = {duration_s}/{dt_s}: need at least 64 samples")
    psi = math.radians(cfg.waves.direction_deg) + math.radians(180.0 - heading_rel_waves_deg)
    env = Environment(cfg, vessel, seed=seed, step_s=dt_s,
                      toggles=EnvironmentToggles(current=False, wind=False))
    cx, cy = math.cos(psi) * speed_m_s, math.sin(psi) * speed_m_s
    out = np.empty((n, 3))
    for k in range(n):
        t = k * dt_s
        w = env.wave_forces(t, cx * t, cy * t, psi)
        out[k] = (w[0] + w[3], w[1] + w[4], w[2] + w[5]) if drift else w[:3]
    return out


def wave_yaw_moment_demand(cfg: EnvironmentConfig, vessel: VesselConfig, *, speed_m_s: float,
                           heading_rel_waves_deg: float, rate_limit_Nm_s: float,
                           seed: int = 1, duration_s: float = 900.0, dt_s: float = 0.05) -> dict:
    """The first-order wave yaw moment N_w(t) on a hull held on a straight course at
    ``speed_m_s`` (``heading_rel_waves_deg``: 180 = head seas, 0 = following, as in
    :func:`force_statistics`), against a yaw-moment rate ``rate_limit_Nm_s`` (N·m/s).

    To hold the course exactly a controller must give τ_r = −N_w, so wherever |dN_w/dt| exceeds
    the drives' rate no controller can — a bound from the sea and the drives alone. The hull's
    motion shifts the waves to the encounter frequency ω_e = ω − k U cos β (β: propagation
    relative to the bow): in quartering seas at a few m/s the energy of the peak moves down
    towards the hull's own yaw dynamics (docs/guidance.md, "Why 3 m/s in the sea is hard").

    Returns the RMS of N_w (N·m), the RMS and 95th percentile of |dN_w/dt| (N·m/s, central
    differences), the share of time |dN_w/dt| > ``rate_limit_Nm_s``, the spectral peak's
    encounter frequency (Hz) and the share of N_w's variance below 0.25 Hz.
    """
    if not (isinstance(rate_limit_Nm_s, int | float) and math.isfinite(rate_limit_Nm_s)
            and rate_limit_Nm_s > 0.0):
        raise ValueError(f"rate_limit_Nm_s = {rate_limit_Nm_s!r}: must be a finite number > 0")
    yaw = wave_load_series(cfg, vessel, speed_m_s=speed_m_s,
                           heading_rel_waves_deg=heading_rel_waves_deg, seed=seed,
                           duration_s=duration_s, dt_s=dt_s, drift=False)[:, 2]
    n = yaw.size
    rate = np.abs(np.gradient(yaw, dt_s)[1:-1])
    spec = np.abs(np.fft.rfft(yaw - yaw.mean())) ** 2
    freq = np.fft.rfftfreq(n, dt_s)
    total = float(spec.sum())
    if float(np.sqrt(np.mean(yaw**2))) < 1e-6:  # head, beam, following: sin 2β = 0, no moment
        total = 0.0
    return {
        "speed_m_s": float(speed_m_s), "heading_rel_waves_deg": float(heading_rel_waves_deg),
        "yaw_rms_Nm": float(np.sqrt(np.mean(yaw**2))),
        "rate_rms_Nm_s": float(np.sqrt(np.mean(rate**2))),
        "rate_p95_Nm_s": float(np.percentile(rate, 95.0)),
        "share_above_rate_limit": float(np.mean(rate > rate_limit_Nm_s)),
        "peak_encounter_hz": float(freq[int(np.argmax(spec))]) if total > 0.0 else 0.0,
        "share_below_0_25_hz": float(spec[freq < 0.25].sum() / total) if total > 0.0 else 0.0,
    }


if __name__ == "__main__":  # python -m sitl.environment [SPEED_M_S]: the table of docs/vessel.md
    import sys

    from autopilot.config import load_config

    _cfg = load_config()
    _u = float(sys.argv[1]) if len(sys.argv) > 1 else 0.0
    print(f"loads at {_u} m/s, RMS (mean) over 1800 s; columns X N, Y N, N N·m")
    for _row in force_statistics(_cfg.environment, _cfg.vessel, speed_m_s=_u):
        print(f"encounter angle μ = {_row['heading_rel_waves_deg']:3.0f}° "
              "(180 head, 90 beam, 0 following):")
        for _i, _name in enumerate(("current", "wind", "wave 1st order", "wave drift")):
            _r = _row["rms"][3 * _i:3 * _i + 3]
            _m = _row["mean"][3 * _i:3 * _i + 3]
            print(f"   {_name:15s} " + "  ".join(f"{a:8.1f} ({b:8.1f})" for a, b in zip(_r, _m,
                                                                                    strict=True)))
    # The wave yaw moment against the drives' yaw-moment rate by differential thrust,
    # 2 drives x thrust_rate_limit_N_s x B_d / 2 (config/guidance.yaml mission_mpc.tau_r_rate_Nm_s)
    _th = _cfg.thrusters
    _rate = 2.0 * _th.thrust_rate_limit_N_s * 0.5 * _th.spacing_m
    print(f"wave yaw moment at {_u} m/s against the drives' {_rate / 1e3:.1f} kN·m/s "
          "(900 s): RMS kN·m | |dN/dt| RMS, p95 kN·m/s | time above the rate | peak Hz | "
          "variance below 0.25 Hz")
    for _rel in (180.0, 135.0, 90.0, 45.0, 30.0, 0.0):
        _d = wave_yaw_moment_demand(_cfg.environment, _cfg.vessel, speed_m_s=_u,
                                    heading_rel_waves_deg=_rel, rate_limit_Nm_s=_rate)
        print(f"   μ = {_rel:3.0f}°: {_d['yaw_rms_Nm'] / 1e3:5.2f} | "
              f"{_d['rate_rms_Nm_s'] / 1e3:5.2f}, "
              f"{_d['rate_p95_Nm_s'] / 1e3:5.2f} | {100 * _d['share_above_rate_limit']:3.0f} % | "
              f"{_d['peak_encounter_hz']:.3f} | {100 * _d['share_below_0_25_hz']:3.0f} %")
