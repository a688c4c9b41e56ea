"""The simulated Explorer: 3-DOF hull + actuators + environment, RK4 at a fixed internal step.

    M ν̇ + C(ν) ν + D(ν) ν = τ(actual thrusts, rudder angles) + τ_env,   η̇ = R(ψ) ν   (Eq. 16)

Integration
    Classical RK4 on (x, y, ψ, u, v, r) at ``simulation.integration_step_s`` (h ≤ 0.01 s),
    whatever the caller's period; :meth:`Plant.step` advances a whole number of internal steps.
    Inside each internal step:

    * the actuators move along their exact closed-form trajectories (sitl/actuators.py), and the
      thrust wrench of Eq. 11 is evaluated at the stage times t, t + h/2, t + h — so the actuator
      path adds no integration error;
    * current and wind are evaluated at every stage from the stage's heading and velocity (they
      depend on the relative flow); their slowly varying fields (speed, direction, gusts) are
      held over the step;
    * the wave load is evaluated once per internal step, at the step's midpoint time and the
      hull's midpoint position estimate, and held over the four stages
      (Environment.wave_forces_step: vectorised over the components and over a 0.1 s block of
      steps). At h = 0.01 s the shortest wave period in the band (≈ 1 s) spans 100 steps, so
      holding the load over a step changes it by < 0.1 %.

Hull model
    A scalar form of the full matrix model (M with x_g, C_RB + C_A, D_L + D_Q) with M⁻¹
    precomputed; for x_g = 0 it is algebraically Eq. 17's decoupled form
    (autopilot.vessel.nu_dot_decoupled) and for x_g ≠ 0 the matrix form
    (autopilot.vessel.nu_dot_matrix); tests/test_plant.py checks both at random states. It is
    written in plain floats because small numpy arrays per RK4 stage would cost ~10× more.

Reported forces
    :class:`PlantSample` reports, for the step just taken, the RK4-weighted mean of each force
    over the step, (k1 + 2 k2 + 2 k3 + k4)/6 per internal step, averaged over the internal steps:
    the constant force that would have produced the same change of momentum. ``tau_env_N`` is
    the total, ``tau_env_slow_N`` the slowly varying part (current + wind + wave drift),
    ``tau_env_N − tau_env_slow_N`` the first-order wave part. ``nu_dot`` is evaluated at the
    step end.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from dataclasses import dataclass

import numpy as np

from autopilot.allocation import ThrusterGeometry, thruster_wrench
from autopilot.config import ExplorerConfig
from autopilot.gnc import wrap_pi
from autopilot.messages import ActuatorCommand, VesselState
from autopilot.vessel import HullParams
from sitl.actuators import Actuators
from sitl.environment import Environment, EnvironmentToggles

_DT_TOL_S = 1e-9


def _frozen(*vals: float) -> np.ndarray:
    a = np.array(vals, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, slots=True)
class PlantSample:
    """What the plant did over one :meth:`Plant.step` (ground truth)."""

    t_s: float  # time at the end of the step
    state: VesselState  # ground truth at t_s; ψ wrapped to [-π, π)
    thrust_port_N: float  # actual delivered thrust at t_s, positive forward
    thrust_stbd_N: float
    rudder_port_rad: float  # actual thrust-vector angle at t_s, positive towards starboard
    rudder_stbd_rad: float
    tau_actuator_N: np.ndarray  # (3,) [τ_u N, τ_v N, τ_r N·m], body, mean over the step
    tau_env_N: np.ndarray  # (3,) total environmental load, body, mean over the step
    tau_env_slow_N: np.ndarray  # (3,) current + wind + wave drift, body, mean over the step
    nu_dot: np.ndarray  # (3,) [u̇ m/s², v̇ m/s², ṙ rad/s²] at t_s
    command_saturated: bool  # the command was outside the drive/rudder limits and was clipped

    @property
    def tau_env_wave_first_order_N(self) -> np.ndarray:
        """First-order (wave-frequency) part of τ_env, mean over the step."""
        return self.tau_env_N - self.tau_env_slow_N


class Plant:
    """The Explorer in the water, stepped in lockstep by its caller.

    Parameters
    ----------
    cfg : the validated config.
    seed : seed of the environment (default ``cfg.simulation.seed``).
    hull : hydrodynamic parameters; default ``HullParams.from_config(cfg.vessel)``, perturbed by
        ``cfg.simulation.parameter_perturbation`` when that is non-zero. A ``hull`` passed here
        is used exactly as given.
    eta0, nu0 : initial pose (x_m, y_m, ψ_rad) in NED and velocity (u, v, r) in body axes.
    env_enabled : master switch of the environment (False: calm water).
    toggles : switch current, wind and waves individually (ANDed with the config's ``enabled``).
    integration_step_s : override of ``cfg.simulation.integration_step_s`` (e.g. for
        convergence studies), finite and in (0, 0.01].
    thrust0_N : initial actual thrust (port, stbd) — e.g. to start already under way.
    load_body_N : a constant external load (X N, Y N, N N·m) in body axes, added to the
        environment's (a known disturbance for tuning and tests; part of ``tau_env_N``).
    """

    def __init__(
        self,
        cfg: ExplorerConfig,
        *,
        seed: int | None = None,
        hull: HullParams | None = None,
        eta0: tuple[float, float, float] = (0.0, 0.0, 0.0),
        nu0: tuple[float, float, float] = (0.0, 0.0, 0.0),
        env_enabled: bool = True,
        toggles: EnvironmentToggles | None = None,
        integration_step_s: float | None = None,
        thrust0_N: tuple[float, float] = (0.0, 0.0),
        load_body_N: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        if not isinstance(cfg, ExplorerConfig):
            raise TypeError(f"cfg must be an ExplorerConfig, got {type(cfg).__name__}")
        h = cfg.simulation.integration_step_s if integration_step_s is None else integration_step_s
        if not (isinstance(h, float | int) and math.isfinite(h) and 0.0 < h <= 0.01):
            raise ValueError(
                f"integration_step_s must be a finite number in (0, 0.01] s, got {h!r}")
        for name, vec in (("eta0", eta0), ("nu0", nu0), ("load_body_N", load_body_N)):
            if len(vec) != 3 or not all(math.isfinite(float(q)) for q in vec):
                raise ValueError(f"{name} must be 3 finite numbers, got {vec!r}")
        if hull is None:
            hull = HullParams.from_config(cfg.vessel)
            if cfg.simulation.parameter_perturbation != 0.0:
                hull = hull.perturbed(cfg.simulation.parameter_perturbation)
        elif not isinstance(hull, HullParams):
            raise TypeError(f"hull must be a HullParams, got {type(hull).__name__}")
        self.cfg = cfg
        self.hull = hull
        self.seed = cfg.simulation.seed if seed is None else seed
        self.h_s = float(h)
        self.geometry = ThrusterGeometry.from_config(cfg.thrusters)
        self.actuators = Actuators(cfg.thrusters)
        self.actuators.reset(thrust_port_N=float(thrust0_N[0]), thrust_stbd_N=float(thrust0_N[1]))
        toggles = toggles if toggles is not None else EnvironmentToggles()
        if not env_enabled:
            toggles = EnvironmentToggles.none()
        self.environment = Environment(cfg.environment, cfg.vessel, seed=self.seed,
                                       step_s=self.h_s, toggles=toggles)
        self._env_flow = self.environment.current_on or self.environment.wind_on
        self._env_waves = self.environment.waves_on
        self._k = 0  # internal steps taken; t = k h exactly
        self._x, self._y, self._psi = (float(q) for q in eta0)
        self._u, self._v, self._r = (float(q) for q in nu0)
        self._setup_hull()
        self._tau_a_end = thruster_wrench(self.geometry, *self.actuators.actual)
        self._last_cmd: ActuatorCommand | None = None
        self.load_body_N = tuple(float(q) for q in load_body_N)

    def _setup_hull(self) -> None:
        p = self.hull
        m, xg = p.mass_kg, p.x_g_m
        # M = [[m11, 0, 0], [0, m22, m xg], [0, m xg, m33 + m xg²]]; invert the 2×2 block.
        a, b, d = p.m22, m * xg, p.m33 + m * xg * xg
        det = a * d - b * b
        self._nu_dot = _make_nu_dot(
            m11=p.m11, i22=d / det, i23=-b / det, i33=a / det, cv=m + p.y_vdot_kg, cr=m * xg,
            cu=m + p.x_udot_kg, xu=p.x_u_kg_s, xuu=p.x_uu_kg_m, yv=p.y_v_kg_s, yvv=p.y_vv_kg_m,
            yr=p.y_r_kg_m_s, nv=p.n_v_kg_m_s, nr=p.n_r_kg_m2_s, nrr=p.n_rr_kg_m2,
        )
        self._flow = _make_flow_load(p, self.environment)

    # ------------------------------------------------------------------ state
    @property
    def t_s(self) -> float:
        """Simulation time (s), a whole number of internal steps."""
        return self._k * self.h_s

    @property
    def state(self) -> VesselState:
        """Ground truth now (ψ wrapped to [-π, π))."""
        return VesselState(t_s=self.t_s, x_m=self._x, y_m=self._y,
                           psi_rad=float(wrap_pi(self._psi)),
                           u_m_s=self._u, v_m_s=self._v, r_rad_s=self._r)

    @property
    def psi_unwrapped_rad(self) -> float:
        """Heading without wrapping (continuous through turns), for manoeuvre analysis."""
        return self._psi

    # ------------------------------------------------------------------ dynamics
    def nu_dot(self, u: float, v: float, r: float, tu: float, tv: float, tr: float
               ) -> tuple[float, float, float]:
        """ν̇ = M⁻¹ (τ − C(ν)ν − D(ν)ν) of this plant's hull in scalar form; τ includes τ_env."""
        return self._nu_dot(u, v, r, tu, tv, tr)

    def step(self, command: ActuatorCommand, dt_s: float) -> PlantSample:
        """Apply ``command`` (held) and advance by ``dt_s``, a whole number of internal steps.

        Raises ``ValueError`` if ``dt_s`` is not finite and > 0 or not a multiple of the
        internal step within 1e-9 s, or if the command holds non-finite values.
        """
        if isinstance(dt_s, bool) or not isinstance(dt_s, float | int) or not math.isfinite(dt_s) \
                or dt_s <= 0.0:
            raise ValueError(f"dt_s must be a finite number > 0 s, got {dt_s!r}")
        h = self.h_s
        n = round(dt_s / h)
        if n < 1 or abs(n * h - dt_s) > _DT_TOL_S:
            raise ValueError(
                f"dt_s = {dt_s!r} s is not a whole number of internal steps of {h!r} s "
                f"(tolerance {_DT_TOL_S} s); use a multiple of simulation.integration_step_s"
            )
        self.actuators.command(command)
        self._last_cmd = command

        act, env, geom = self.actuators, self.environment, self.geometry
        nu_dot, flow = self._nu_dot, self._flow
        env_flow, env_waves = self._env_flow, self._env_waves
        h2, h6 = 0.5 * h, h / 6.0
        x, y, psi, u, v, r = self._x, self._y, self._psi, self._u, self._v, self._r
        a0 = self._tau_a_end
        sa_u = sa_v = sa_r = 0.0  # Σ of RK4-weighted means: actuator, env total, env slow
        se_u = se_v = se_r = 0.0
        ss_u = ss_v = ss_r = 0.0
        wx = wy = wn = dx = dy = dn = 0.0
        fx = fy = fn = 0.0
        lx, ly, ln = self.load_body_N
        ex, ey, en = wx + dx + lx, wy + dy + ly, wn + dn + ln
        k0 = self._k
        for i in range(n):
            if act.at_setpoint:
                am = a1 = a0
            else:
                am = thruster_wrench(geom, *act.advance(h))
                a1 = thruster_wrench(geom, *act.actual)
            if env_flow:
                env.advance()
                fv = env.flow_velocities_ned_m_s
            # stage 1
            c, s = math.cos(psi), math.sin(psi)
            k1x, k1y = c * u - s * v, s * u + c * v
            if env_waves:
                wx, wy, wn, dx, dy, dn = env.wave_forces_step(k0 + i, x, y, psi, k1x, k1y)
            ex, ey, en = wx + dx + lx, wy + dy + ly, wn + dn + ln  # waves + constant load,
            # held over the stages
            if env_flow:
                fx1, fy1, fn1 = flow(c, s, u, v, r, fv)
            else:
                fx1 = fy1 = fn1 = 0.0
            k1u, k1v, k1r = nu_dot(u, v, r, a0[0] + ex + fx1, a0[1] + ey + fy1,
                                   a0[2] + en + fn1)
            # stage 2
            u2, v2, r2, p2 = u + h2 * k1u, v + h2 * k1v, r + h2 * k1r, psi + h2 * r
            c, s = math.cos(p2), math.sin(p2)
            if env_flow:
                fx2, fy2, fn2 = flow(c, s, u2, v2, r2, fv)
            else:
                fx2 = fy2 = fn2 = 0.0
            k2u, k2v, k2r = nu_dot(u2, v2, r2, am[0] + ex + fx2, am[1] + ey + fy2,
                                   am[2] + en + fn2)
            k2x, k2y = c * u2 - s * v2, s * u2 + c * v2
            # stage 3
            u3, v3, r3, p3 = u + h2 * k2u, v + h2 * k2v, r + h2 * k2r, psi + h2 * r2
            c, s = math.cos(p3), math.sin(p3)
            if env_flow:
                fx3, fy3, fn3 = flow(c, s, u3, v3, r3, fv)
            else:
                fx3 = fy3 = fn3 = 0.0
            k3u, k3v, k3r = nu_dot(u3, v3, r3, am[0] + ex + fx3, am[1] + ey + fy3,
                                   am[2] + en + fn3)
            k3x, k3y = c * u3 - s * v3, s * u3 + c * v3
            # stage 4
            u4, v4, r4, p4 = u + h * k3u, v + h * k3v, r + h * k3r, psi + h * r3
            c, s = math.cos(p4), math.sin(p4)
            if env_flow:
                fx4, fy4, fn4 = flow(c, s, u4, v4, r4, fv)
            else:
                fx4 = fy4 = fn4 = 0.0
            k4u, k4v, k4r = nu_dot(u4, v4, r4, a1[0] + ex + fx4, a1[1] + ey + fy4,
                                   a1[2] + en + fn4)
            k4x, k4y = c * u4 - s * v4, s * u4 + c * v4

            x += h6 * (k1x + 2.0 * (k2x + k3x) + k4x)
            y += h6 * (k1y + 2.0 * (k2y + k3y) + k4y)
            psi += h6 * (r + 2.0 * (r2 + r3) + r4)
            u += h6 * (k1u + 2.0 * (k2u + k3u) + k4u)
            v += h6 * (k1v + 2.0 * (k2v + k3v) + k4v)
            r += h6 * (k1r + 2.0 * (k2r + k3r) + k4r)

            # RK4-weighted means of the loads over this internal step
            sa_u += (a0[0] + 4.0 * am[0] + a1[0]) / 6.0
            sa_v += (a0[1] + 4.0 * am[1] + a1[1]) / 6.0
            sa_r += (a0[2] + 4.0 * am[2] + a1[2]) / 6.0
            if env_flow:
                fx = (fx1 + 2.0 * (fx2 + fx3) + fx4) / 6.0
                fy = (fy1 + 2.0 * (fy2 + fy3) + fy4) / 6.0
                fn = (fn1 + 2.0 * (fn2 + fn3) + fn4) / 6.0
            se_u += ex + fx
            se_v += ey + fy
            se_r += en + fn
            ss_u += dx + fx + lx
            ss_v += dy + fy + ly
            ss_r += dn + fn + ln
            a0 = a1

        self._x, self._y, self._psi, self._u, self._v, self._r = x, y, psi, u, v, r
        self._k = k0 + n
        self._tau_a_end = a0
        if not (math.isfinite(u) and math.isfinite(v) and math.isfinite(r)
                and math.isfinite(x) and math.isfinite(y) and math.isfinite(psi)):
            raise FloatingPointError(
                f"plant state is no longer finite at t = {self.t_s:.3f} s "
                f"(x, y, ψ, u, v, r = {x}, {y}, {psi}, {u}, {v}, {r})"
            )
        c, s = math.cos(psi), math.sin(psi)
        fxe, fye, fne = (flow(c, s, u, v, r, env.flow_velocities_ned_m_s) if env_flow
                         else (0.0, 0.0, 0.0))
        nd = nu_dot(u, v, r, a0[0] + ex + fxe, a0[1] + ey + fye, a0[2] + en + fne)
        inv = 1.0 / n
        tp, ts, dp, ds = act.actual
        return PlantSample(
            t_s=self.t_s,
            state=VesselState(t_s=self.t_s, x_m=x, y_m=y, psi_rad=float(wrap_pi(psi)),
                              u_m_s=u, v_m_s=v, r_rad_s=r),
            thrust_port_N=tp, thrust_stbd_N=ts, rudder_port_rad=dp, rudder_stbd_rad=ds,
            tau_actuator_N=_frozen(sa_u * inv, sa_v * inv, sa_r * inv),
            tau_env_N=_frozen(se_u * inv, se_v * inv, se_r * inv),
            tau_env_slow_N=_frozen(ss_u * inv, ss_v * inv, ss_r * inv),
            nu_dot=_frozen(*nd),
            command_saturated=act.saturated,
        )


def _make_flow_load(p: HullParams, env: Environment):
    """Current + wind load (X N, Y N, N N·m) at heading (cos ψ, sin ψ) and ground velocity
    (u, v, r), given ``fv`` = :attr:`Environment.flow_velocities_ned_m_s` of this step: the
    wind's Eq. 14 load (:func:`sitl.environment.relative_flow_load`) and the current through
    the hull's own hydrodynamics in relative velocity (:func:`autopilot.vessel.current_load`),
    written out with local constants because it runs at every RK4 stage (a test checks both)."""
    a11, a22 = p.x_udot_kg, p.y_vdot_kg
    xu, xuu, yv, yvv, nv = p.x_u_kg_s, p.x_uu_kg_m, p.y_v_kg_s, p.y_vv_kg_m, p.n_v_kg_m_s
    dm = a11 - a22
    kx, ky, kn = env.wind_coefficients
    current_on, wind_on = env.current_on, env.wind_on
    sqrt = math.sqrt

    def flow(c: float, s: float, u: float, v: float, r: float,
             fv: tuple[float, float, float, float]) -> tuple[float, float, float]:
        cn, ce, wn, we = fv
        x = y = n = 0.0
        if wind_on:
            wx, wy = wn * c + we * s - u, we * c - wn * s - v
            w, w0 = sqrt(wx * wx + wy * wy), sqrt(u * u + v * v)
            x = kx * (w * wx + w0 * u)
            y = ky * (w * wy + w0 * v)
            n = -2.0 * kn * (wx * wy - u * v)
        if current_on:
            uc, vc = cn * c + ce * s, ce * c - cn * s
            ur, vr = u - uc, v - vc
            x += xu * uc + xuu * (abs(u) * u - abs(ur) * ur) + dm * r * vc
            y += yv * vc + yvv * (abs(v) * v - abs(vr) * vr) + dm * r * uc
            n += -dm * (u * v - ur * vr) + nv * vc
        return x, y, n

    return flow


def _make_nu_dot(*, m11: float, i22: float, i23: float, i33: float, cv: float, cr: float,
                 cu: float, xu: float, xuu: float, yv: float, yvv: float, yr: float, nv: float,
                 nr: float, nrr: float):
    """ν̇ = M⁻¹ (τ − C(ν)ν − D(ν)ν) as a closure over the hull constants (local-variable speed).

    C(ν) = C_RB + C_A is skew with c13 = −(m + Y_v̇) v − m x_g r and c23 = (m + X_u̇) u
    (autopilot.vessel.coriolis_matrix, y_g = 0); D(ν) = D_L + D_Q(ν) of Eqs. 9–10; M⁻¹ has
    entries 1/m11 and the inverse (i22, i23, i33) of the sway–yaw block.
    """

    def nu_dot(u: float, v: float, r: float, tu: float, tv: float, tr: float
               ) -> tuple[float, float, float]:
        c13 = -cv * v - cr * r
        c23 = cu * u
        fu = tu - c13 * r - (xu + xuu * abs(u)) * u
        fv = tv - c23 * r - (yv + yvv * abs(v)) * v - yr * r
        fr = tr + c13 * u + c23 * v - nv * v - (nr + nrr * abs(r)) * r
        return fu / m11, i22 * fv + i23 * fr, i23 * fv + i33 * fr

    return nu_dot


# --------------------------------------------------------------------------- benchmark
def bench(cfg: ExplorerConfig, n_steps: int = 2000, dt_s: float = 0.1) -> dict[str, float]:
    """Wall time per ``dt_s`` plant step with every environment component on, a turning
    manoeuvre with moving rudders. Returns median and p99 in milliseconds."""
    plant = Plant(cfg, seed=1, nu0=(1.5, 0.0, 0.0))
    times = []
    for k in range(n_steps):
        a = 0.3 * math.sin(0.05 * k)  # rudders always moving: the slow actuator path
        cmd = ActuatorCommand(t_s=plant.t_s, thrust_port_N=3000.0, thrust_stbd_N=2500.0,
                              rudder_port_rad=a, rudder_stbd_rad=a)
        t0 = time.perf_counter()
        plant.step(cmd, dt_s)
        times.append(time.perf_counter() - t0)
    times.sort()
    return {"median_ms": 1e3 * statistics.median(times),
            "p99_ms": 1e3 * times[int(0.99 * (len(times) - 1))],
            "steps": float(n_steps), "dt_s": dt_s,
            "internal_steps_per_call": round(dt_s / plant.h_s)}


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.plant --bench``: time the plant's 0.1 s step."""
    from autopilot.config import ConfigError, load_config

    ap = argparse.ArgumentParser(prog="python -m sitl.plant", description=main.__doc__)
    ap.add_argument("--bench", action="store_true", help="time 0.1 s plant steps")
    ap.add_argument("--config", default=None, help="config file (default config/explorer.yaml)")
    ap.add_argument("--steps", type=int, default=2000, help="number of 0.1 s steps to time")
    args = ap.parse_args(argv)
    if not args.bench:
        ap.print_help()
        return 0
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    res = bench(cfg, n_steps=args.steps)
    print(f"plant step of {res['dt_s']} s ({res['internal_steps_per_call']} RK4 steps, "
          f"current + wind + waves on): median {res['median_ms']:.3f} ms, "
          f"p99 {res['p99_ms']:.3f} ms over {int(res['steps'])} steps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
