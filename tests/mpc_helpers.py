"""Shared by the MPC tests: the QPs of a recorded closed-loop run, and random convex QPs."""

from __future__ import annotations

import functools

import numpy as np

from autopilot.control.mpc import IncrementalMpc


@functools.lru_cache(maxsize=4)
def _recorded(controller: str, duration_s: float) -> tuple:
    from autopilot.config import load_config
    from sitl import scenarios

    recorded = []
    orig = IncrementalMpc.solve

    def recording(self, *args, **kw):
        recorded.append((args, kw))
        return orig(self, *args, **kw)

    IncrementalMpc.solve = recording
    try:
        scenarios.run_scenario(load_config(), "test1", controller, seed=1, duration_s=duration_s)
    finally:
        IncrementalMpc.solve = orig
    return tuple(recorded)


def recorded_solves(controller: str, duration_s: float) -> tuple:
    """The (args, kwargs) of every ``IncrementalMpc.solve`` call of a Test 1 run (seed 1, the
    default sea, the shipped configs) of ``controller`` over ``duration_s``: the same QPs a
    controller really meets, to replay through other solvers. Recorded once per process per
    (controller, duration); the solves do not change their arguments, so replays can share
    them."""
    return _recorded(controller, float(duration_s))


def random_qp(rng: np.random.Generator, n: int, m_box: int, m_gen: int):
    """A strictly convex QP ½zᵀPz + qᵀz, lo ≤ Az ≤ hi, with ``m_box`` box rows and ``m_gen``
    general rows, every other general lower bound infinite: (p, q, a, lo, hi)."""
    l_ = rng.normal(size=(n, n))
    p = l_ @ l_.T + 0.1 * np.eye(n)
    q = rng.normal(scale=3.0, size=n)
    a = np.vstack([np.eye(n)[:m_box], rng.normal(size=(m_gen, n))])
    lo = np.concatenate([-rng.uniform(0.1, 1.0, m_box), -rng.uniform(0.5, 2.0, m_gen)])
    hi = np.concatenate([rng.uniform(0.1, 1.0, m_box), rng.uniform(0.5, 2.0, m_gen)])
    lo[m_box::2] = -np.inf
    return p, q, a, lo, hi
