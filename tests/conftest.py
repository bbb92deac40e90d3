"""Shared fixtures: the built-in mast in the thesis' main configuration."""
import numpy as np
import pytest

from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import build_system


def mast(sets=(), height=11000.0, load=1000.0, params="table-7.2"):
    """(system, parameters) for the built-in mast with --set overrides."""
    model = load_model(None, list(sets))
    return build_system(model, height, load), resolve_parameters(model, params, height, load)


@pytest.fixture(scope="session")
def mast_11m():
    return mast()


@pytest.fixture
def rng():
    return np.random.default_rng(7)
