"""The controller on the estimate: ``run_scenario(..., estimator="ekf")`` and ``usv-sim run
--estimator``; the issue-8 figures (RMS errors, outage, faults, cost ratio)."""

from __future__ import annotations

import pytest

from sitl.cli import main
from sitl.scenarios import run_scenario


def test_ekf_run_reports_the_estimator_keys_and_plots(cfg, tmp_path):
    from sitl.plots_estimation import plot_estimate

    res = run_scenario(cfg, "test1", "rdo-mpc", seed=2, duration_s=15.0, estimator="ekf")
    e = res.metrics["estimator"]
    for key in ("rms_position_m", "rms_heading_rad", "rms_surge_m_s", "rejected_measurements",
                "peak_position_error_m", "filter_step_ms"):
        assert key in e, key
    assert set(e["rejected_measurements"]) == {"gnss_position", "gnss_velocity", "heading",
                                               "yaw_rate", "total"}
    assert res.metrics["estimator_kind"] == "ekf"
    assert len(res.log.est_state) == len(res.log.t_s) == 150
    paths = plot_estimate(res, tmp_path)
    assert paths[0].exists() and paths[0].stat().st_size > 10_000


def test_truth_run_has_no_estimator_and_bad_estimator_is_an_error(cfg, capsys):
    res = run_scenario(cfg, "test1", "los-pid", duration_s=2.0)
    assert "estimator" not in res.metrics
    with pytest.raises(ValueError, match=r"estimator must be one of \('truth', 'ekf'\)"):
        run_scenario(cfg, "test1", "los-pid", duration_s=2.0, estimator="ukf")
    with pytest.raises(SystemExit):
        main(["run", "test1", "--controller", "mpc", "--estimator", "ukf"])
    assert "invalid choice: 'ukf'" in capsys.readouterr().err
