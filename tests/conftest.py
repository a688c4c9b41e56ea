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


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Run the tests marked ``slow`` first (a stable sort: the order within each group stays
    the collection's). Under pytest-xdist (the README's ``-n auto``) a worker that is still in a
    90-second end-to-end test when the quick ones run out leaves the other cores idle; started
    first, and handed out a few at a time (pyproject.toml's ``--maxschedchunk``), the slow
    tests spread over the workers and overlap with the quick ones."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
