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

#: The slowest test files from a clean machine (cold compilation cache), slowest first,
#: from `pytest --durations=0` summed per file. They start first, so that no long file is
#: left for last: xdist's own order (most tests first) started the extra studies' 400 s
#: quick run 16.5 minutes into a cold run.
SLOWEST_FIRST = (
    "test_extra_studies.py", "test_continuation.py", "test_sensitivity.py", "test_seeds.py",
    "test_devices.py", "test_solve.py", "test_studies.py", "test_compile.py",
    "test_notebooks.py", "test_analysis.py",
)  # fmt: skip


def pytest_collection_modifyitems(items):
    """Run the files in `SLOWEST_FIRST` order, then the rest as collected (a stable sort:
    each file keeps its own order)."""
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="session")
def params():
    return rj.RotorParams()


@pytest.fixture(scope="session")
def params_loaded():
    return rj.RotorParams(beta=0.5)
