"""usv-sitl bench-bus: a short real run between two processes on the gateway. Timing is not
asserted (noisy machine); the structure, the accounting and the absence of loss are."""

from __future__ import annotations

import json

import pytest

from sitl.sitl_cli import build_parser, main


@pytest.mark.slow
def test_bus_bench_short_run_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    rc = main(["bench-bus", "--frames", "40", "--rate-hz", "200", "--steps-hz", "100,400",
               "--step-s", "0.25", "--drain-s", "0.3", "--json", str(out)])
    assert rc == 0
    result = json.loads(out.read_text())
    lat = result["latency_ms"]
    assert lat["n"] == 40 and result["latency_lost"] == 0
    assert 0.0 < lat["min"] <= lat["median"] <= lat["p99"] <= lat["max"]
    assert lat["rate_hz"] == 200.0
    assert [s["target_hz"] for s in result["steps"]] == [100.0, 400.0]
    for s in result["steps"]:
        assert s["sent"] == round(s["target_hz"] * 0.25) and s["lost"] == 0
        assert s["received"] == s["sent"]
    sustained = [s["achieved_hz"] for s in result["steps"] if s["sustained"]]
    assert result["frames_per_s"] == (max(sustained) if sustained else None)
    assert "latency at 200 Hz over 40 frames" in capsys.readouterr().out


def test_bus_bench_cli_rejects_bad_arguments(capsys):
    parser = build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["bench-bus", "--steps-hz", "400,100"])
    assert "rates must be positive and rising" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["bench-bus", "--rate-hz", "-1"])
    assert "must be > 0" in capsys.readouterr().err
    assert main(["bench-bus", "--frames", "3"]) == 2
    assert "--frames must be >= 10" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args([])
