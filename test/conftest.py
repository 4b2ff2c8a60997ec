"""Shared fixtures: the shipped configurations and their models."""

import pytest

from drill_sim import load_parameters, make_model


@pytest.fixture(scope="session")
def torsional_params():
    return load_parameters("torsional")


@pytest.fixture(scope="session")
def full_params():
    return load_parameters("full")


@pytest.fixture(scope="session")
def torsional(torsional_params):
    return make_model(torsional_params)


@pytest.fixture(scope="session")
def full(full_params):
    return make_model(full_params)
