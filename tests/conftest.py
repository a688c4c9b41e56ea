"""Shared fixtures."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from autopilot.config import DEFAULT_CONFIG_PATH, ExplorerConfig, load_config


@pytest.fixture(scope="session")
def cfg() -> ExplorerConfig:
    return load_config()


@pytest.fixture()
def raw_cfg() -> dict:
    """A fresh, mutable copy of the default config as plain YAML data."""
    return copy.deepcopy(yaml.safe_load(Path(DEFAULT_CONFIG_PATH).read_text()))
