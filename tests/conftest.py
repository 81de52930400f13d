import os
import tempfile
from pathlib import Path

# One persistent XLA compilation cache for the run: the pytest-xdist workers, the notebook
# kernels and the CLI subprocesses reuse each other's compiled programs.
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(tempfile.gettempdir()) / "rotorjax-tests-xla-cache")
)

# The two pytest-xdist workers already use both cores: one host device each. The tests of
# results on 1 and 2 devices run their own processes (tests/test_devices.py).
os.environ.setdefault("ROTORJAX_HOST_DEVICES", "1")

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])

import pytest

import rotorjax as rj


@pytest.fixture(scope="session")
def params():
    return rj.RotorParams()


@pytest.fixture(scope="session")
def params_loaded():
    return rj.RotorParams(beta=0.5)
