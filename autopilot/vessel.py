"""The 3-DOF Explorer hull model of Section 2.1 as pure functions.

Notation (Fossen): η = [x, y, ψ] in NED (m, m, rad), ν = [u, v, r] in body axes (m/s, m/s,
rad/s), τ = [τ_u, τ_v, τ_r] (N, N, N·m). Damping coefficients are stored positive
("positive is dissipative"), as Table 1 prints them; added-mass values are magnitudes.

    M ν̇ + C(ν) ν + D(ν) ν = τ + τ_env          (Eq. 16)
    M = M_RB + M_A,  C = C_RB + C_A,  D = D_L + D_Q(ν)
    η̇ = R(ψ) ν

The same :class:`HullParams` feeds the plant (``sitl/``) and the controller's prediction model,
so a perturbed plant is a second instance, never a global.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from autopilot.config import VesselConfig


@dataclass(frozen=True, slots=True)
class HullParams:
    """Hydrodynamic parameters of the hull, SI units, damping positive-dissipative."""

    mass_kg: float
    izz_kg_m2: float
    x_g_m: float
    x_udot_kg: float  # added-mass magnitudes
    y_vdot_kg: float
    n_rdot_kg_m2: float
    x_u_kg_s: float  # linear damping D_L
    y_v_kg_s: float
    y_r_kg_m_s: float
    n_v_kg_m_s: float
    n_r_kg_m2_s: float
    x_uu_kg_m: float  # quadratic damping D_Q diagonal
    y_vv_kg_m: float
    n_rr_kg_m2: float

    @classmethod
    def from_config(cls, v: VesselConfig) -> HullParams:
        a, dl, dq = v.added_mass, v.linear_damping, v.quadratic_damping
        return cls(
            mass_kg=v.mass_kg,
            izz_kg_m2=v.izz_kg_m2,
            x_g_m=v.x_g_m,
            x_udot_kg=a.x_udot_kg,
            y_vdot_kg=a.y_vdot_kg,
            n_rdot_kg_m2=a.n_rdot_kg_m2,
            x_u_kg_s=dl.x_u_kg_s,
            y_v_kg_s=dl.y_v_kg_s,
            y_r_kg_m_s=dl.y_r_kg_m_s,
            n_v_kg_m_s=dl.n_v_kg_m_s,
            n_r_kg_m2_s=dl.n_r_kg_m2_s,
            x_uu_kg_m=dq.x_uu_kg_m,
            y_vv_kg_m=dq.y_vv_kg_m,
            n_rr_kg_m2=dq.n_rr_kg_m2,
        )

    # m11, m22, m33 of Eq. 17
    @property
    def m11(self) -> float:
        return self.mass_kg + self.x_udot_kg

    @property
    def m22(self) -> float:
        return self.mass_kg + self.y_vdot_kg

    @property
    def m33(self) -> float:
        return self.izz_kg_m2 + self.n_rdot_kg_m2

    def perturbed(self, fraction: float) -> HullParams:
        """The plant of Test 1's "10 % parameter perturbation".

        The paper does not say which way the parameters move. We take the adverse pattern:
        inertia and added mass up by ``fraction`` (slower response), every damping coefficient
        down by ``fraction`` (less damping, a more unstable sway–yaw mode). ``fraction = 0``
        returns an equal copy.
        """
        if not -0.5 <= fraction <= 0.5:
            raise ValueError(f"perturbation fraction must be in [-0.5, 0.5], got {fraction}")
        up, down = 1.0 + fraction, 1.0 - fraction
        return replace(
            self,
            mass_kg=self.mass_kg * up,
            izz_kg_m2=self.izz_kg_m2 * up,
            x_udot_kg=self.x_udot_kg * up,
            y_vdot_kg=self.y_vdot_kg * up,
            n_rdot_kg_m2=self.n_rdot_kg_m2 * up,
            x_u_kg_s=self.x_u_kg_s * down,
            y_v_kg_s=self.y_v_kg_s * down,
            y_r_kg_m_s=self.y_r_kg_m_s * down,
            n_v_kg_m_s=self.n_v_kg_m_s * down,
            n_r_kg_m2_s=self.n_r_kg_m2_s * down,
            x_uu_kg_m=self.x_uu_kg_m * down,
            y_vv_kg_m=self.y_vv_kg_m * down,
            n_rr_kg_m2=self.n_rr_kg_m2 * down,
        )


def mass_matrix(p: HullParams) -> np.ndarray:
    """M = M_RB + M_A (Eqs. 3–4) with Y_ṙ = N_v̇ = 0."""
    m, xg = p.mass_kg, p.x_g_m
    m_rb = np.array([[m, 0.0, 0.0], [0.0, m, m * xg], [0.0, m * xg, p.izz_kg_m2 + m * xg * xg]])
    m_a = np.diag([p.x_udot_kg, p.y_vdot_kg, p.n_rdot_kg_m2])
    return m_rb + m_a


def coriolis_matrix(p: HullParams, nu: np.ndarray) -> np.ndarray:
    """C(ν) = C_RB(ν) + C_A(ν) (Eqs. 5–7), skew-symmetric, y_g = 0.

    Added-mass magnitudes are stored positive, so Fossen's −X_u̇ u becomes +x_udot_kg·u.
    """
    u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
    m, xg = p.mass_kg, p.x_g_m
    c13 = -m * (xg * r + v)
    c23 = m * u
    c_rb = np.array([[0.0, 0.0, c13], [0.0, 0.0, c23], [-c13, -c23, 0.0]])
    a13 = -p.y_vdot_kg * v
    a23 = p.x_udot_kg * u
    c_a = np.array([[0.0, 0.0, a13], [0.0, 0.0, a23], [-a13, -a23, 0.0]])
    return c_rb + c_a


def damping_matrix(p: HullParams, nu: np.ndarray) -> np.ndarray:
    """D(ν) = D_L + D_Q(ν) (Eqs. 8–10); cross quadratic terms are not given (0)."""
    u, v, r = abs(float(nu[0])), abs(float(nu[1])), abs(float(nu[2]))
    return np.array(
        [
            [p.x_u_kg_s + p.x_uu_kg_m * u, 0.0, 0.0],
            [0.0, p.y_v_kg_s + p.y_vv_kg_m * v, p.y_r_kg_m_s],
            [0.0, p.n_v_kg_m_s, p.n_r_kg_m2_s + p.n_rr_kg_m2 * r],
        ]
    )


def nu_dot_matrix(p: HullParams, nu: np.ndarray, tau: np.ndarray, m_inv: np.ndarray) -> np.ndarray:
    """ν̇ = M⁻¹ (τ − C(ν)ν − D(ν)ν), the full matrix form (Eq. 16). ``tau`` includes τ_env."""
    nu = np.asarray(nu, dtype=float)
    return m_inv @ (np.asarray(tau, dtype=float) - coriolis_matrix(p, nu) @ nu
                    - damping_matrix(p, nu) @ nu)


def nu_dot_decoupled(p: HullParams, nu: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """ν̇ from the decoupled form of Eq. 17 (x_g = 0), plus the Y_r/N_v cross damping.

    m11 u̇ − m22 v r = τ_u − X_u u − X_|u|u |u| u
    m22 v̇ + m11 u r = τ_v − Y_v v − Y_|v|v |v| v − Y_r r
    m33 ṙ − (m11 − m22) u v = τ_r − N_r r − N_|r|r |r| r − N_v v

    The Munk term's sign follows from C(ν) = C_RB + C_A (tests check both forms agree).
    This is the fast path used by the plant and the controller; it assumes x_g = 0.
    """
    u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
    m11, m22, m33 = p.m11, p.m22, p.m33
    du = (tau[0] + m22 * v * r - p.x_u_kg_s * u - p.x_uu_kg_m * abs(u) * u) / m11
    dv = (tau[1] - m11 * u * r - p.y_v_kg_s * v - p.y_vv_kg_m * abs(v) * v - p.y_r_kg_m_s * r) / m22
    dr = (
        tau[2]
        + (m11 - m22) * u * v
        - p.n_r_kg_m2_s * r
        - p.n_rr_kg_m2 * abs(r) * r
        - p.n_v_kg_m_s * v
    ) / m33
    return np.array([du, dv, dr])


def current_load(
    p: HullParams, u_c: float, v_c: float, u: float, v: float, r: float
) -> tuple[float, float, float]:
    """The load (X N, Y N, N N·m) that a water current puts on the hull, as an addition to the
    calm-water model of :func:`nu_dot_matrix` evaluated at the ground velocity ν = (u, v, r).

    Relative-velocity model (Fossen 2021, §10.3; irrotational current, constant in NED): the
    rigid body moves with ν, the hydrodynamics (added mass and damping) act on ν_r = ν − ν_c,
    ν_c = (u_c, v_c, 0) the current in body axes:

        M_RB ν̇ + C_RB(ν)ν + M_A ν̇_r + C_A(ν_r)ν_r + D(ν_r)ν_r = τ,   ν̇_c = (r v_c, −r u_c, 0)

    so the load is C_A(ν)ν + D(ν)ν − C_A(ν_r)ν_r − D(ν_r)ν_r + M_A ν̇_c. A hull drifting with
    the water (ν_r = 0) feels exactly −(C_A(ν)ν + D(ν)ν) + M_A ν̇_c: the calm-water terms are
    undone and its motion relative to the water is the calm-water motion.
    """
    a11, a22 = p.x_udot_kg, p.y_vdot_kg
    ur, vr = u - u_c, v - v_c
    x = (p.x_u_kg_s * u_c + p.x_uu_kg_m * (abs(u) * u - abs(ur) * ur)
         + (a11 - a22) * r * v_c)
    y = (p.y_v_kg_s * v_c + p.y_vv_kg_m * (abs(v) * v - abs(vr) * vr)
         + (a11 - a22) * r * u_c)
    n = (a22 - a11) * (u * v - ur * vr) + p.n_v_kg_m_s * v_c
    return x, y, n


def eta_dot(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """η̇ = R(ψ) ν."""
    c, s = math.cos(eta[2]), math.sin(eta[2])
    return np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])


def kinetic_energy_J(p: HullParams, nu: np.ndarray) -> float:
    """½ νᵀ M ν, the hull's kinetic energy including added mass."""
    nu = np.asarray(nu, dtype=float)
    return 0.5 * float(nu @ mass_matrix(p) @ nu)


def steady_surge_thrust_N(p: HullParams, u_m_s: float) -> float:
    """Total thrust that holds surge speed ``u_m_s`` through the water on a straight line
    (v = r = 0): X_u u + X_|u|u |u| u, the inverse of :func:`steady_surge_speed_m_s`."""
    return p.x_u_kg_s * u_m_s + p.x_uu_kg_m * abs(u_m_s) * u_m_s


def steady_surge_speed_m_s(p: HullParams, thrust_N: float) -> float:
    """Root of X_u u + X_|u|u |u| u = T (straight line, v = r = 0)."""
    a, b = p.x_uu_kg_m, p.x_u_kg_s
    sign = 1.0 if thrust_N >= 0 else -1.0
    t = abs(thrust_N)
    if a == 0.0:
        return sign * t / b
    return sign * (-b + math.sqrt(b * b + 4.0 * a * t)) / (2.0 * a)


def sway_yaw_growth_rate_s(p: HullParams, u_m_s: float) -> float:
    """Largest real part of the linearised sway–yaw eigenvalues at surge speed ``u_m_s``.

    Positive means the hull is directionally unstable at that speed.
    """
    n = np.array(
        [
            [p.y_v_kg_s, p.m11 * u_m_s + p.y_r_kg_m_s],
            [(p.m22 - p.m11) * u_m_s + p.n_v_kg_m_s, p.n_r_kg_m2_s],
        ]
    )
    a = -np.linalg.solve(np.diag([p.m22, p.m33]), n)
    return float(np.max(np.linalg.eigvals(a).real))
