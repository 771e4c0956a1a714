"""Shared fixtures: the paper scenario and its design are computed once per session."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
# No on-disk certificate cache in tests (each session computes what it checks); the cache's own
# tests point WORKBENCH_CACHE at a temporary directory.
os.environ["WORKBENCH_CACHE"] = "off"

import pytest

from workbench.scenario import Scenario
from workbench.synthesis import design


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario()


@pytest.fixture(scope="session")
def paper_design(scenario):
    return design(scenario)
