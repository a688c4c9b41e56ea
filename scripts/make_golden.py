"""Regenerate the golden closed-loop runs in tests/golden/ (seeded, short).

    .venv/bin/python scripts/make_golden.py

Each CSV holds t, x_e, y_e, ψ_e, τ_u, τ_r of a 20 s run; tests/test_golden.py compares a fresh
run against it at the tolerance stated there. Regenerate only when a change of behaviour is
intended, and say why in the commit.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from autopilot.config import load_config  # noqa: E402
from sitl.scenarios import run_scenario  # noqa: E402

GOLDEN = ROOT / "tests" / "golden"
CASES = [
    ("test1", "rdo-mpc", 1),
    ("test1", "mpc", 1),
    ("test1", "los-pid", 1),
    ("test1", "asmc", 1),
]
DURATION_S = 20.0


def run_case(scenario: str, controller: str, seed: int) -> np.ndarray:
    res = run_scenario(load_config(), scenario, controller, seed=seed, duration_s=DURATION_S)
    log = res.log
    return np.column_stack([log.t_s, np.asarray(log.err), np.asarray(log.demand)])


def path_for(scenario: str, controller: str, seed: int) -> Path:
    return GOLDEN / f"{scenario}_{controller}_seed{seed}.csv"


def main() -> None:
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for case in CASES:
        data = run_case(*case)
        np.savetxt(path_for(*case), data, delimiter=",", fmt="%.9g",
                   header="t_s,x_e_m,y_e_m,psi_e_rad,tau_u_N,tau_r_Nm", comments="")
        print(f"wrote {path_for(*case)}")


if __name__ == "__main__":
    main()
