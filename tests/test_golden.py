"""Short seeded closed-loop runs against committed CSVs (scripts/make_golden.py regenerates).

Tolerance: 1e-6 m / 1e-6 rad on the errors and 1e-3 N / N·m on the inputs over 20 s. The runs
are deterministic (seeded environment, no wall clock in the loop); the slack covers OSQP's and
BLAS's floating-point reordering across machines, not behaviour changes.
"""

from __future__ import annotations

import numpy as np
import pytest

from scripts.make_golden import CASES, path_for, run_case


@pytest.mark.parametrize(("scenario", "controller", "seed"), CASES)
def test_golden_run(scenario, controller, seed):
    ref = np.loadtxt(path_for(scenario, controller, seed), delimiter=",", skiprows=1)
    new = run_case(scenario, controller, seed)
    assert new.shape == ref.shape
    np.testing.assert_allclose(new[:, 1:4], ref[:, 1:4], atol=1e-6, rtol=0,
                               err_msg=f"{scenario}/{controller} errors, seed {seed}")
    np.testing.assert_allclose(new[:, 4:6], ref[:, 4:6], atol=1e-3, rtol=0,
                               err_msg=f"{scenario}/{controller} inputs, seed {seed}")
