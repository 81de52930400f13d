import jax

jax.config.update("jax_enable_x64", True)

import pytest

import rotorjax as rj


@pytest.fixture(scope="session")
def params():
    return rj.RotorParams()


@pytest.fixture(scope="session")
def params_loaded():
    return rj.RotorParams(beta=0.5)
