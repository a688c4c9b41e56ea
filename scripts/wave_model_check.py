"""Does the way the first-order wave load enters the hull decide the waves-on results?
(docs/controller.md, "With waves").

The plant (sitl/plant.py) adds the first-order wave force, Froude–Krylov × C_b (1 + A_ii/M_ii),
to the manoeuvring model, whose added-mass, Munk and damping terms act on the velocity through
the still water (less the current). Strip theory's relative-motion hypothesis does it
differently, and this script swaps that in without touching the plant:

* Froude–Krylov part, C_b F_box, at the fixed-point fluid acceleration (unchanged);
* the diffraction (added-mass) part, C_b (A_ii/M_ii) F_box, with the fluid acceleration's
  derivative taken along the hull's path, i.e. each component scaled by ω_e/ω = 1 − k ṡ/ω
  (ṡ the hull's speed along the waves' direction): in following seas at speed it shrinks;
* the hydrodynamic terms (C_A(ν_r)ν_r + D(ν_r)ν_r) on the velocity relative to the water
  including its orbital motion, ν_r = ν − ν_c − ν_o, with ν_o = C_b F_box / (M_ii ω) in
  quadrature (the hull-averaged orbital velocity whose time derivative gives the
  Froude–Krylov force) — so the sideslip of a hull carried by the orbital flow has no Munk
  moment.

Each run starts on the reference (drives trimmed) with waves alone and reports per seed
whether the heading was held and when |ψ_e| first exceeded 0.5 rad. The direct wave sum per
internal step makes the variant ≈ 3× slower than the plant's blocked sum.

    .venv/bin/python scripts/wave_model_check.py [--controllers rdo-mpc,los-pid]
        [--seeds 3] [--waves 1.0] [--speed 5]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from autopilot.config import ExplorerConfig, load_config
from sitl import scenarios
from sitl.disturbance import scaled_config
from sitl.environment import froude_krylov_box
from sitl.plant import Plant


class RelativeMotionWaves:
    """The relative-motion wave load, installed on one :class:`Plant` (see module doc)."""

    def __init__(self, plant: Plant) -> None:
        env, cfg, p = plant.environment, plant.cfg, plant.hull
        vs, wv = cfg.vessel, cfg.environment.waves
        rho = cfg.environment.water_density_kg_m3
        om, a = env.wave_omega_rad_s, env.wave_amplitude_m
        cx, cy, cn = froude_krylov_box(om, vs.length_m, vs.beam_m, vs.draft_m, rho,
                                       cfg.environment.gravity_m_s2)
        cb = p.mass_kg / (rho * vs.length_m * vs.beam_m * vs.draft_m)
        box = np.vstack([cx * a, cy * a, cn * a])
        self._w_fk = cb * box
        scales = np.array([[wv.first_order_scale_x], [wv.first_order_scale_y],
                           [wv.first_order_scale_n]])
        self._w_am = (scales - cb) * box  # the config's scale less C_b: the diffraction part
        self._w_orb = cb * box / (np.array([[p.mass_kg], [p.mass_kg], [p.izz_kg_m2]]) * om)
        self._om, self._k, self._phi = om, env.wave_number_rad_m, env.wave_phase_rad
        self._chi = env._wave_chi
        self._cchi, self._schi = math.cos(self._chi), math.sin(self._chi)
        self._drift = env._drift
        self._amp = a
        self._hp = (p.x_udot_kg, p.y_vdot_kg, p.x_u_kg_s, p.x_uu_kg_m, p.y_v_kg_s, p.y_vv_kg_m,
                    p.y_r_kg_m_s, p.n_v_kg_m_s, p.n_r_kg_m2_s, p.n_rr_kg_m2)
        self._env = env
        self._h = plant.h_s
        self.nu_o = (0.0, 0.0, 0.0)
        self._flow0 = plant._flow
        env.wave_forces_step = self.wave_forces_step  # held per internal step, as the plant's
        plant._flow = self.flow
        plant._env_flow = True  # the orbital flow needs the per-stage load even without current

    def wave_forces_step(self, k: int, x_m: float, y_m: float, psi_rad: float,
                         xdot_m_s: float, ydot_m_s: float) -> tuple[float, ...]:
        h = self._h
        s = (x_m + 0.5 * h * xdot_m_s) * self._cchi + (y_m + 0.5 * h * ydot_m_s) * self._schi
        sdot = xdot_m_s * self._cchi + ydot_m_s * self._schi
        th = self._phi + self._om * (k + 0.5) * h - self._k * s
        sin, cos = np.sin(th), np.cos(th)
        beta = self._chi - psi_rad
        cb, sb = math.cos(beta), math.sin(beta)
        s2b = 2.0 * sb * cb
        w = self._w_fk + self._w_am * (1.0 - self._k * sdot / self._om)
        fx, fy = w[0] @ sin, w[1] @ sin
        fn = w[2] @ cos
        self.nu_o = (cb * float(self._w_orb[0] @ cos), sb * float(self._w_orb[1] @ cos),
                     s2b * float(self._w_orb[2] @ sin))
        env2 = abs(self._amp @ np.exp(1j * th)) ** 2
        dx, dy, dn = self._drift
        return (-cb * fx, -sb * fy, s2b * fn, dx * cb * env2, dy * sb * env2, dn * s2b * env2)

    def _hydro(self, u: float, v: float, r: float, ur: float, vr: float, rr: float):
        """C_A(ν_r)ν_r + D(ν_r)ν_r (the frame's rotation r kept in C_A)."""
        a11, a22, xu, xuu, yv, yvv, yr, nv, nr, nrr = self._hp
        return (-a22 * vr * r + (xu + xuu * abs(ur)) * ur,
                a11 * ur * r + (yv + yvv * abs(vr)) * vr + yr * rr,
                (a22 - a11) * ur * vr + nv * vr + (nr + nrr * abs(rr)) * rr)

    def flow(self, c: float, s: float, u: float, v: float, r: float, fv) -> tuple[float, ...]:
        x, y, n = self._flow0(c, s, u, v, r, fv)
        uo, vo, ro = self.nu_o
        cn, ce = (fv[0], fv[1]) if self._env.current_on else (0.0, 0.0)
        uc, vc = cn * c + ce * s, ce * c - cn * s
        h0 = self._hydro(u, v, r, u - uc, v - vc, r)
        h1 = self._hydro(u, v, r, u - uc - uo, v - vc - vo, r - ro)
        return x + h0[0] - h1[0], y + h0[1] - h1[1], n + h0[2] - h1[2]


def run(cfg: ExplorerConfig, controller: str, seed: int, speed_m_s: float,
        relative_motion: bool) -> str:
    """One on-reference Test 2 run with waves alone: 'held' or 'lost@T s'."""
    plant_cls = scenarios.Plant

    def factory(*a, **k):
        plant = plant_cls(*a, **k)
        if relative_motion:
            RelativeMotionWaves(plant)
        return plant

    scenarios.Plant = factory
    try:
        r = scenarios.run_scenario(cfg, "test2", controller, seed=seed, waves=True,
                                   start="on-reference", reference_speed_m_s=speed_m_s)
    finally:
        scenarios.Plant = plant_cls
    e = np.abs(np.array(r.log.err)[:, 2])
    k = np.nonzero(e > 0.5)[0]
    if not r.metrics["lost_track"] and not len(k):
        return "held"
    return f"lost@{r.log.t_s[k[0]]:.0f}s" if len(k) else "lost"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controllers", default="rdo-mpc,los-pid")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--waves", type=float, default=1.0, help="scale on the default sea")
    ap.add_argument("--speed", type=float, default=5.0, help="reference speed, m/s")
    a = ap.parse_args(argv)
    cfg = scaled_config(load_config(), current=0.0, wind=0.0, waves=a.waves)
    for ctrl in a.controllers.split(","):
        for rm in (False, True):
            res = [run(cfg, ctrl, s, a.speed, rm) for s in range(1, a.seeds + 1)]
            name = "relative motion" if rm else "plant (force)  "
            print(f"{ctrl:8s} {name} waves × {a.waves}, {a.speed} m/s: "
                  + " ".join(f"{s}:{x}" for s, x in enumerate(res, 1)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
