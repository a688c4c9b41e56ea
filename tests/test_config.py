"""Bad configuration is an error that names the file, the key and the rule."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from autopilot.config import ConfigError, load_config, parse_config


def _write(tmp_path: Path, data: dict) -> Path:
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_default_config_loads_with_table_values(cfg):
    assert cfg.vessel.mass_kg == 9800.0
    assert cfg.vessel.added_mass.y_vdot_kg == 10972.0
    assert cfg.limits.tau_r_max_Nm == 46600.0
    assert cfg.thrusters.rudder_max_angle_rad == pytest.approx(0.6108652, abs=1e-6)


def test_config_is_immutable(cfg):
    with pytest.raises(Exception):  # noqa: B017 - pydantic raises ValidationError on frozen
        cfg.vessel.mass_kg = 1.0


@pytest.mark.parametrize(
    ("mutate", "key", "phrase"),
    [
        (lambda d: d["vessel"].__setitem__("mas_kg", 1.0), "vessel.mas_kg", "unknown key"),
        (lambda d: d["vessel"].pop("mass_kg"), "vessel.mass_kg", "missing required key"),
        (lambda d: d["vessel"].__setitem__("mass_kg", "heavy"), "vessel.mass_kg", "valid number"),
        (lambda d: d["vessel"].__setitem__("mass_kg", -5.0), "vessel.mass_kg", "greater than 0"),
        (lambda d: d["vessel"].__setitem__("mass_kg", True), "vessel.mass_kg", "valid number"),
        (
            lambda d: d["thrusters"].__setitem__("rudder_max_angle_deg", 95.0),
            "thrusters.rudder_max_angle_deg",
            "less than 90",
        ),
        (
            lambda d: d["simulation"].__setitem__("integration_step_s", 0.05),
            "simulation.integration_step_s",
            "less than or equal to 0.01",
        ),
        (
            lambda d: d["environment"]["waves"].__setitem__("n_components", 2.5),
            "environment.waves.n_components",
            "valid integer",
        ),
        (
            lambda d: d["environment"]["current"].__setitem__("speed_m_s", float("nan")),
            "environment.current.speed_m_s",
            "finite number",
        ),
        (
            lambda d: d["vehicle"]["navigation"].__setitem__("stop_decel_m_s2", 0.0),
            "vehicle.navigation.stop_decel_m_s2",
            "greater than or equal to 0.05",
        ),
        (
            lambda d: d["vehicle"]["navigation"].__setitem__("stop_decel_m_s2", float("inf")),
            "vehicle.navigation.stop_decel_m_s2",
            "finite number",
        ),
        (
            lambda d: d["vehicle"]["navigation"].__setitem__("stop_min_speed_m_s", -1.0),
            "vehicle.navigation.stop_min_speed_m_s",
            "greater than or equal to 0",
        ),
        (lambda d: d.__setitem__("extra_section", {}), "extra_section", "unknown key"),
        (lambda d: d.pop("limits"), "limits", "missing required key"),
        (
            lambda d: d["environment"]["waves"].__setitem__("omega_max_rad_s", 0.5),
            "environment.waves",
            "omega_max_rad_s",
        ),
    ],
)
def test_bad_config_names_file_key_and_rule(tmp_path, raw_cfg, mutate, key, phrase):
    mutate(raw_cfg)
    path = _write(tmp_path, raw_cfg)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = str(info.value)
    assert str(path) in msg
    assert f"'{key}" in msg
    assert phrase in msg


def test_cross_field_check_names_both_keys(raw_cfg):
    raw_cfg["thrusters"]["spacing_m"] = 4.0
    with pytest.raises(ConfigError, match=r"thrusters\.spacing_m.*vessel\.beam_m"):
        parse_config(raw_cfg, "x.yaml")


def test_duplicate_yaml_key_is_an_error(tmp_path):
    p = tmp_path / "dup.yaml"
    p.write_text("vessel:\n  mass_kg: 1\n  mass_kg: 2\n")
    with pytest.raises(ConfigError, match=r"dup\.yaml: duplicate key 'mass_kg' at line 3"):
        load_config(p)


def test_missing_file_and_bad_yaml_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.yaml: cannot read"):
        load_config(tmp_path / "nope.yaml")
    p = tmp_path / "broken.yaml"
    p.write_text("vessel: [unclosed\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml: not valid YAML"):
        load_config(p)
    p.write_text("- a\n- b\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml: top level must be a mapping"):
        load_config(p)
