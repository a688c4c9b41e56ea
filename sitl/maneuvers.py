"""Standard IMO manoeuvres (MSC.137(76), MSC/Circ.1053) on the simulated Explorer.

* **Speed trial** — both thrusters at full forward thrust, rudders centred, from rest until the
  surge speed is steady (change < 1e-4 m/s over 10 s).
* **Turning circle** — approach on a straight course at the steady speed of the approach thrust
  (full thrust by default, the IMO "test speed"), then both vector rudders hard over to
  starboard (−rudder_max_angle: the thrust vectors point to port, the stern is pushed to port,
  the bow turns to starboard) with the thrust held, until the heading has changed by 720°.
  Advance and transfer are the along- and across-course distances of the CG at 90° of heading
  change, the tactical diameter the across-course distance at 180°, all measured from the
  point where the rudder is ordered; the steady turn rate is the mean yaw rate between 360° and
  720° of heading change.
* **Zig-zag** — the Z-manoeuvre α/α (10/10 by default, 20/20 with ``--angle 20``): from the
  approach, rudders to α to starboard; when the heading has changed α to starboard, rudders to α
  to port; when it is α to port, back to starboard; and so on. The first (second) overshoot
  angle is how far the heading goes beyond α after the first (second) rudder reversal.

The approach in calm water is exactly straight (the inputs are symmetric). With ``--env`` the
approach holds the heading with a PD yaw law through :class:`autopilot.allocation.Allocator`
(a test-rig helmsman, not the project's controller); the manoeuvre itself is open loop on the
actuators, as IMO prescribes. The hull is directionally unstable above ~1 m/s
(``usv-sim modes``), so large overshoots are the honest result, not a fault of the rig.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.config import ExplorerConfig
from autopilot.gnc import sat
from autopilot.messages import ActuatorCommand
from autopilot.vessel import (
    HullParams,
    steady_surge_speed_m_s,
    steady_surge_thrust_N,
    sway_yaw_growth_rate_s,
)
from sitl.extras import pyplot
from sitl.plant import Plant, PlantSample

DT_S = 0.1  # s; command period of the manoeuvre rig (the plant integrates at its own step)


@dataclass
class Record:
    """Time series of a run (ground truth and actuators), appended every DT_S."""

    t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    psi_rad: list[float] = field(default_factory=list)  # unwrapped
    u_m_s: list[float] = field(default_factory=list)
    v_m_s: list[float] = field(default_factory=list)
    r_rad_s: list[float] = field(default_factory=list)
    thrust_port_N: list[float] = field(default_factory=list)
    thrust_stbd_N: list[float] = field(default_factory=list)
    rudder_port_rad: list[float] = field(default_factory=list)
    rudder_stbd_rad: list[float] = field(default_factory=list)
    tau_u_N: list[float] = field(default_factory=list)
    tau_v_N: list[float] = field(default_factory=list)
    tau_r_Nm: list[float] = field(default_factory=list)
    tau_env_u_N: list[float] = field(default_factory=list)
    tau_env_v_N: list[float] = field(default_factory=list)
    tau_env_r_Nm: list[float] = field(default_factory=list)
    tau_env_slow_u_N: list[float] = field(default_factory=list)
    tau_env_slow_v_N: list[float] = field(default_factory=list)
    tau_env_slow_r_Nm: list[float] = field(default_factory=list)

    def add(self, plant: Plant, s: PlantSample) -> None:
        st = s.state
        vals = (s.t_s, st.x_m, st.y_m, plant.psi_unwrapped_rad, st.u_m_s, st.v_m_s, st.r_rad_s,
                s.thrust_port_N, s.thrust_stbd_N, s.rudder_port_rad, s.rudder_stbd_rad,
                *s.tau_actuator_N.tolist(), *s.tau_env_N.tolist(), *s.tau_env_slow_N.tolist())
        for name, val in zip(self.columns(), vals, strict=True):
            getattr(self, name).append(val)

    @staticmethod
    def columns() -> list[str]:
        return list(Record.__dataclass_fields__)

    def array(self, name: str) -> np.ndarray:
        return np.asarray(getattr(self, name))

    def write_csv(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        cols = self.columns()
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for row in zip(*(getattr(self, c) for c in cols), strict=True):
                w.writerow([f"{v:.6g}" for v in row])


def _cmd(t: float, tp: float, ts: float, dp: float, ds: float) -> ActuatorCommand:
    return ActuatorCommand(t_s=t, thrust_port_N=tp, thrust_stbd_N=ts, rudder_port_rad=dp,
                           rudder_stbd_rad=ds)


class _Approach:
    """Straight approach at the steady speed of ``thrust_each_N`` per drive, on heading 0.

    Calm water: direct symmetric commands. With an environment: PD heading hold through the
    allocation (gains for ω_n = 1 rad/s, ζ = 0.8 on m33; limited by the allocator)."""

    def __init__(self, cfg: ExplorerConfig, thrust_each_N: float, env: bool) -> None:
        self.thrust = thrust_each_N
        self.env = env
        self.alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
        m33 = HullParams.from_config(cfg.vessel).m33
        self.kp, self.kd = m33 * 1.0, 2.0 * 0.8 * m33
        self.prev: ActuatorCommand | None = None

    def command(self, t: float, psi: float, r: float) -> ActuatorCommand:
        if not self.env:
            return _cmd(t, self.thrust, self.thrust, 0.0, 0.0)
        res = self.alloc.allocate(t, 2.0 * self.thrust, -self.kp * psi - self.kd * r,
                                  self.prev, DT_S if self.prev is not None else None)
        self.prev = res.command
        return res.command


def _plant(cfg: ExplorerConfig, env: bool, seed: int | None, u0: float, thrust_each: float
           ) -> Plant:
    return Plant(cfg, seed=seed, env_enabled=env, nu0=(u0, 0.0, 0.0),
                 thrust0_N=(thrust_each, thrust_each))


def speed_trial(cfg: ExplorerConfig, *, env: bool = False, seed: int | None = None,
                max_time_s: float = 900.0) -> tuple[dict, Record]:
    """Both drives at full forward thrust, rudders centred, from rest to steady speed."""
    f = cfg.thrusters.max_forward_thrust_N
    plant = Plant(cfg, seed=seed, env_enabled=env)
    rec = Record()
    cmd = _cmd(0.0, f, f, 0.0, 0.0)
    window = round(10.0 / DT_S)
    while plant.t_s < max_time_s:
        rec.add(plant, plant.step(cmd, DT_S))
        if len(rec.u_m_s) > window and abs(rec.u_m_s[-1] - rec.u_m_s[-1 - window]) < 1e-4:
            break
    u = rec.array("u_m_s")
    u_steady = float(np.mean(u[-window:])) if env else float(u[-1])
    expected = steady_surge_speed_m_s(plant.hull, 2.0 * f)
    t90 = float(rec.array("t_s")[np.argmax(u >= 0.9 * u_steady)])
    return {
        "total_thrust_N": 2.0 * f,
        "steady_speed_m_s": u_steady,
        "damping_root_speed_m_s": expected,
        "time_to_90pct_speed_s": t90,
        "duration_s": float(rec.t_s[-1]),
        "environment": env,
    }, rec


def _interp_at_heading(rec: Record, k0: int, dpsi: float) -> tuple[float, float, float] | None:
    """(t, along, across) when the heading change from sample k0 first reaches |dpsi|."""
    psi = rec.array("psi_rad")[k0:] - rec.psi_rad[k0]
    sgn = math.copysign(1.0, dpsi)
    idx = np.nonzero(sgn * psi >= abs(dpsi))[0]
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return rec.t_s[k0], 0.0, 0.0
    w = (abs(dpsi) - sgn * psi[i - 1]) / (sgn * psi[i] - sgn * psi[i - 1])
    x = rec.array("x_m")[k0:]
    y = rec.array("y_m")[k0:]
    t = rec.array("t_s")[k0:]
    c, s = math.cos(rec.psi_rad[k0]), math.sin(rec.psi_rad[k0])
    dx = x[i - 1] + w * (x[i] - x[i - 1]) - x[0]
    dy = y[i - 1] + w * (y[i] - y[i - 1]) - y[0]
    return float(t[i - 1] + w * (t[i] - t[i - 1])), c * dx + s * dy, -s * dx + c * dy


def approach_thrust_each_N(cfg: ExplorerConfig, *, thrust_fraction: float = 1.0,
                           approach_speed_m_s: float | None = None) -> float:
    """Thrust per drive for the approach: a fraction of full thrust, or the thrust whose
    steady straight-line speed is ``approach_speed_m_s`` (X_u u + X_|u|u u² = 2 T)."""
    f = cfg.thrusters.max_forward_thrust_N
    if approach_speed_m_s is None:
        return thrust_fraction * f
    hull = HullParams.from_config(cfg.vessel)
    u = approach_speed_m_s
    t = 0.5 * steady_surge_thrust_N(hull, u)
    u_max = steady_surge_speed_m_s(hull, 2.0 * f)
    if not 0.0 < u <= u_max:
        raise ValueError(f"approach speed must be in (0, {u_max:.3f}] m/s (full thrust), got {u}")
    return t


def _approach(cfg: ExplorerConfig, env: bool, seed: int | None, thrust_fraction: float,
              approach_speed_m_s: float | None, approach_s: float):
    """The straight approach shared by the turning circle and the zig-zag: steady thrust with a
    heading hold for ``approach_s``. Returns (thrust each N, plant, record, execute index,
    unwrapped heading at execute)."""
    thrust = approach_thrust_each_N(cfg, thrust_fraction=thrust_fraction,
                                    approach_speed_m_s=approach_speed_m_s)
    hull = HullParams.from_config(cfg.vessel)
    u0 = steady_surge_speed_m_s(hull, 2.0 * thrust)
    plant = _plant(cfg, env, seed, u0, thrust)
    helm = _Approach(cfg, thrust, env)
    rec = Record()
    while plant.t_s < approach_s - 1e-9:
        rec.add(plant, plant.step(helm.command(plant.t_s, plant.psi_unwrapped_rad,
                                               plant.state.r_rad_s), DT_S))
    return thrust, plant, rec, len(rec.t_s) - 1, plant.psi_unwrapped_rad


def turning_circle(cfg: ExplorerConfig, *, env: bool = False, seed: int | None = None,
                   thrust_fraction: float = 1.0, approach_speed_m_s: float | None = None,
                   approach_s: float = 20.0, max_time_s: float = 600.0) -> tuple[dict, Record]:
    """IMO turning circle to starboard: approach, then both rudders hard over."""
    thrust, plant, rec, k0, psi0 = _approach(cfg, env, seed, thrust_fraction,
                                             approach_speed_m_s, approach_s)
    hard = -cfg.thrusters.rudder_max_angle_rad  # thrust vectors to port: turn to starboard
    while plant.t_s < approach_s + max_time_s:
        rec.add(plant, plant.step(_cmd(plant.t_s, thrust, thrust, hard, hard), DT_S))
        if plant.psi_unwrapped_rad - psi0 >= math.radians(720.0):
            break
    at90 = _interp_at_heading(rec, k0, math.radians(90.0))
    at180 = _interp_at_heading(rec, k0, math.radians(180.0))
    at360 = _interp_at_heading(rec, k0, math.radians(360.0))
    psi = rec.array("psi_rad") - psi0
    sel = (psi >= math.radians(360.0)) & (np.arange(psi.size) > k0)
    r_steady = float(np.mean(rec.array("r_rad_s")[sel])) if np.any(sel) else None
    u_turn = float(np.mean(np.hypot(rec.array("u_m_s")[sel], rec.array("v_m_s")[sel]))) \
        if np.any(sel) else None
    res = {
        "advance_m": at90[1] if at90 else None,
        "transfer_m": at90[2] if at90 else None,
        "tactical_diameter_m": at180[2] if at180 else None,
        "steady_turn_rate_rad_s": r_steady,
        "steady_turn_rate_deg_s": math.degrees(r_steady) if r_steady is not None else None,
        "steady_speed_in_turn_m_s": u_turn,
        "steady_turning_diameter_m": 2.0 * u_turn / r_steady if r_steady else None,
        "time_to_90deg_s": at90[0] - rec.t_s[k0] if at90 else None,
        "time_to_360deg_s": at360[0] - rec.t_s[k0] if at360 else None,
        "approach_speed_m_s": rec.u_m_s[k0],
        "approach_thrust_each_N": thrust,
        "rudder_deg": math.degrees(hard),
        "execute_index": k0,
        "environment": env,
        "length_m": cfg.vessel.length_m,
    }
    return res, rec


def zigzag(cfg: ExplorerConfig, *, env: bool = False, seed: int | None = None,
           angle_deg: float = 10.0, thrust_fraction: float = 1.0,
           approach_speed_m_s: float | None = None, approach_s: float = 20.0,
           reversals: int = 4, max_time_s: float = 300.0) -> tuple[dict, Record]:
    """IMO Z-manoeuvre α/α, first execute to starboard."""
    if not 0.0 < angle_deg <= cfg.thrusters.rudder_max_angle_deg:
        raise ValueError(f"angle_deg must be in (0, {cfg.thrusters.rudder_max_angle_deg}], "
                         f"got {angle_deg!r}")
    thrust, plant, rec, k0, psi0 = _approach(cfg, env, seed, thrust_fraction,
                                             approach_speed_m_s, approach_s)
    a = math.radians(angle_deg)
    side = 1.0  # +1: heading change to starboard ordered (rudder −α), −1: to port
    reversal_idx: list[int] = []
    while plant.t_s < approach_s + max_time_s and len(reversal_idx) < reversals:
        d = -side * a
        rec.add(plant, plant.step(_cmd(plant.t_s, thrust, thrust, d, d), DT_S))
        if side * (plant.psi_unwrapped_rad - psi0) >= a:
            side = -side
            reversal_idx.append(len(rec.t_s) - 1)
    psi = np.degrees(rec.array("psi_rad") - psi0)

    def overshoot(n: int) -> float | None:
        # after reversal n (0-based) the heading keeps going the old way: peak beyond α
        if len(reversal_idx) <= n:
            return None
        i0 = reversal_idx[n]
        i1 = reversal_idx[n + 1] if len(reversal_idx) > n + 1 else len(psi)
        seg = psi[i0:i1 + 1]
        sgn = 1.0 if n % 2 == 0 else -1.0
        return float(np.max(sgn * seg) - angle_deg)

    t_rev = [rec.t_s[i] for i in reversal_idx]
    res = {
        "first_overshoot_deg": overshoot(0),
        "second_overshoot_deg": overshoot(1),
        "third_overshoot_deg": overshoot(2),
        "angle_deg": angle_deg,
        "initial_turning_time_s": t_rev[0] - rec.t_s[k0] if t_rev else None,
        "reversal_times_s": [t - rec.t_s[k0] for t in t_rev],
        "completed": len(reversal_idx) >= 3,  # both overshoots measured to the next reversal
        "max_heading_change_deg": float(np.max(np.abs(psi[k0:]))),
        "approach_speed_m_s": rec.u_m_s[k0],
        "approach_thrust_each_N": thrust,
        "execute_index": k0,
        "environment": env,
    }
    return res, rec


def growth_rates(cfg: ExplorerConfig, speeds_m_s: list[float] | None = None) -> dict:
    """Sway–yaw growth rate (largest real eigenvalue part) vs surge speed, nominal and the
    perturbed hull (``simulation.parameter_perturbation``, or Test 1's 10 % if that is 0)."""
    hull = HullParams.from_config(cfg.vessel)
    frac = cfg.simulation.parameter_perturbation or 0.1
    pert = hull.perturbed(frac)
    u_max = steady_surge_speed_m_s(hull, 2.0 * cfg.thrusters.max_forward_thrust_N)
    speeds = speeds_m_s or [0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0,
                            round(u_max, 2)]
    rows = [{"u_m_s": u, "growth_rate_s": sway_yaw_growth_rate_s(hull, u),
             "growth_rate_perturbed_s": sway_yaw_growth_rate_s(pert, u)} for u in speeds]
    # neutral speed: bisection on the nominal growth rate
    lo, hi = 0.01, u_max
    if sway_yaw_growth_rate_s(hull, lo) < 0.0 < sway_yaw_growth_rate_s(hull, hi):
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if sway_yaw_growth_rate_s(hull, mid) < 0.0 else (lo, mid)
        neutral = 0.5 * (lo + hi)
    else:
        neutral = None
    return {"perturbation": frac, "neutral_speed_m_s": neutral, "rows": rows}


# --------------------------------------------------------------------------- plots
def _plot_turning(res: dict, rec: Record, path: Path) -> None:
    plt = pyplot()

    k0 = res["execute_index"]
    x, y = rec.array("x_m") - rec.x_m[k0], rec.array("y_m") - rec.y_m[k0]
    fig, ax = plt.subplots(figsize=(5.5, 5.0), dpi=90)
    show = x[: k0 + 1] > -3.0 * res["length_m"] - np.ptp(x[k0:])  # last part of the approach
    ax.plot(y[: k0 + 1][show], x[: k0 + 1][show], "0.6", lw=1.5, label="approach")
    ax.plot(y[k0:], x[k0:], "C0", lw=1.5, label="rudders hard over (stbd)")
    if res["advance_m"] is not None:
        ax.plot(res["transfer_m"], res["advance_m"], "C1o",
                label=f"90°: advance {res['advance_m']:.1f} m, transfer {res['transfer_m']:.1f} m")
    if res["tactical_diameter_m"] is not None:
        ax.axvline(res["tactical_diameter_m"], color="C2", ls="--", lw=1,
                   label=f"tactical diameter {res['tactical_diameter_m']:.1f} m")
    ax.set_xlabel("east of execute point (m)")
    ax.set_ylabel("north of execute point (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"Turning circle, approach {res['approach_speed_m_s']:.2f} m/s"
                 + (" (environment on)" if res["environment"] else " (calm water)"), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _plot_zigzag(res: dict, rec: Record, path: Path) -> None:
    plt = pyplot()

    k0 = res["execute_index"]
    t = rec.array("t_s")[k0:] - rec.t_s[k0]
    psi = np.degrees(rec.array("psi_rad")[k0:] - rec.psi_rad[k0])
    rud = -np.degrees(rec.array("rudder_port_rad")[k0:])  # plotted as "to starboard" positive
    fig, ax = plt.subplots(figsize=(6.5, 3.6), dpi=90)
    ax.plot(t, psi, "C0", label="heading change (deg, + stbd)")
    ax.plot(t, rud, "C3", lw=1, label="rudder (deg, + = turn to stbd)")
    a = res["angle_deg"]
    for lvl in (a, -a):
        ax.axhline(lvl, color="0.5", ls=":", lw=0.8)
    lim = sat(float(np.max(np.abs(psi))) + 10.0, 3 * a, 720.0)
    ax.set_ylim(-lim, lim)
    ax.set_xlabel("time from execute (s)")
    ax.set_ylabel("deg")
    first, second = res["first_overshoot_deg"], res["second_overshoot_deg"]
    fmt = lambda v: "n/a" if v is None else f"{v:.1f}°"  # noqa: E731
    ax.set_title(f"Zig-zag {a:g}/{a:g}, approach {res['approach_speed_m_s']:.2f} m/s: "
                 f"overshoots {fmt(first)}, {fmt(second)}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _plot_speed(res: dict, rec: Record, path: Path) -> None:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6.0, 3.2), dpi=90)
    ax.plot(rec.t_s, rec.u_m_s, "C0", label="surge speed")
    ax.axhline(res["damping_root_speed_m_s"], color="C1", ls="--", lw=1,
               label=f"root of X_u u + X_|u|u u² = T: {res['damping_root_speed_m_s']:.3f} m/s")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("u (m/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"Speed trial, T = {res['total_thrust_N']:.0f} N", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# --------------------------------------------------------------------------- CLI
def _json_default(o: object) -> object:
    if isinstance(o, np.floating | np.integer):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _emit(res: dict, json_path: str | None) -> None:
    text = json.dumps(res, indent=2, default=_json_default)
    if json_path:
        p = Path(json_path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text + "\n")
    print(text)


def _run_maneuver(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    seed = args.seed
    approach = {"thrust_fraction": args.thrust_fraction,
                "approach_speed_m_s": args.approach_speed}
    suffix = "" if args.approach_speed is None else f"_u{args.approach_speed:g}"
    if args.name == "speed-trial":
        res, rec = speed_trial(cfg, env=args.env, seed=seed)
        plot, fname = _plot_speed, "speed_trial.png"
    elif args.name == "turning-circle":
        res, rec = turning_circle(cfg, env=args.env, seed=seed, **approach)
        plot, fname = _plot_turning, f"turning_circle{suffix}.png"
    else:
        res, rec = zigzag(cfg, env=args.env, seed=seed, angle_deg=args.angle, **approach)
        plot, fname = _plot_zigzag, f"zigzag_{args.angle:g}{suffix}.png"
    if args.csv:
        rec.write_csv(args.csv)
    if args.plots:
        d = Path(args.plots)
        d.mkdir(parents=True, exist_ok=True)
        plot(res, rec, d / fname)
    _emit(res, args.json)
    return 0


def _run_modes(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    res = growth_rates(cfg)
    print(f"sway–yaw growth rate (largest real eigenvalue part, 1/s); "
          f"perturbed = {res['perturbation']:+.0%} pattern of HullParams.perturbed")
    print(f"{'u (m/s)':>8} {'nominal':>9} {'perturbed':>10}")
    for row in res["rows"]:
        print(f"{row['u_m_s']:8.2f} {row['growth_rate_s']:+9.3f} "
              f"{row['growth_rate_perturbed_s']:+10.3f}")
    if res["neutral_speed_m_s"] is not None:
        print(f"neutral (zero growth) speed, nominal hull: {res['neutral_speed_m_s']:.3f} m/s")
    if args.json:
        p = Path(args.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(res, indent=2) + "\n")
    return 0


def _fraction(text: str) -> float:
    v = float(text)
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return v


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``maneuver`` and ``modes`` to the ``usv-sim`` parser."""
    p = sub.add_parser("maneuver", help="IMO speed trial, turning circle or zig-zag",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", choices=["speed-trial", "turning-circle", "zigzag"])
    p.add_argument("--json", metavar="FILE", help="write the results as JSON")
    p.add_argument("--plots", metavar="DIR", help="write a PNG plot into DIR")
    p.add_argument("--csv", metavar="FILE", help="write the time series as CSV")
    p.add_argument("--env", action="store_true",
                   help="current, wind and waves on (default: calm water)")
    p.add_argument("--seed", type=int, default=None, help="environment seed (default: config)")
    p.add_argument("--angle", type=float, default=10.0,
                   help="zig-zag rudder and heading angle in deg (10 → 10/10, 20 → 20/20)")
    p.add_argument("--thrust-fraction", type=_fraction, default=1.0,
                   help="approach thrust as a fraction of full forward thrust (default 1)")
    p.add_argument("--approach-speed", type=float, default=None, metavar="M_S",
                   help="approach at this steady speed instead (overrides --thrust-fraction)")
    p.set_defaults(handler=_run_maneuver)
    m = sub.add_parser("modes", help="sway–yaw growth rate of the hull vs speed")
    m.add_argument("--json", metavar="FILE", help="write the table as JSON")
    m.set_defaults(handler=_run_modes)
