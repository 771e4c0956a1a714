"""Shared fixtures: the paper scenario and its design are computed once per session."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest

from workbench.scenario import Scenario
from workbench.synthesis import design


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario()


@pytest.fixture(scope="session")
def paper_design(scenario):
    return design(scenario)
