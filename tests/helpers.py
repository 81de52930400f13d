"""Shared assertions and the catalogue of model points and solver paths of the test suite."""

import dataclasses
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np

import rotorjax as rj


def assert_significant(actual, desired, digits=6):
    """Assert agreement to `digits` significant digits (within 0.55 units of the last one)."""
    actual, desired = np.asarray(actual, dtype=float), np.asarray(desired, dtype=float)
    unit = 10.0 ** (np.floor(np.log10(np.abs(desired))) - (digits - 1))
    np.testing.assert_array_less(np.abs(actual - desired), 0.55 * unit)


def assert_agree_to_scale(actual, desired, rtol):
    """Assert that states (..., 8) agree to `rtol` of their largest size, displacements (m)
    and velocities (m/s) each: the error of a solve is relative to the trajectory's scale,
    not to each element (a component near zero carries the same absolute error). Disc and
    casing share a scale: the solver's `atol` is one for all displacements, so the casing's
    error (its motion some 100× smaller) is of the disc's size (5e-10 of the casing's
    scale seen at rtol 5e-11)."""
    actual = np.asarray(actual, dtype=float).reshape(-1, 8)
    desired = np.asarray(desired, dtype=float).reshape(-1, 8)
    for part in (slice(0, 4), slice(4, 8)):
        scale = np.max(np.abs(desired[:, part]))
        np.testing.assert_allclose(actual[:, part], desired[:, part], rtol=0, atol=rtol * scale)


def run_on_host_devices(script: str, devices: int, environ: dict | None = None) -> dict:
    """`python -c script` in a fresh process with `devices` host devices (rotorjax's own
    `ROTORJAX_HOST_DEVICES`, no `XLA_FLAGS` unless `environ` gives one) and the variables
    of `environ`, from the repository root; its last stdout line, parsed as JSON."""
    env = {**os.environ, "ROTORJAX_HOST_DEVICES": str(devices), "JAX_PLATFORMS": "cpu"}
    env.pop("XLA_FLAGS", None)
    env.update(environ or {})
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, check=True, cwd=Path(__file__).parent.parent)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


# --- model points ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ModelPoint:
    """A point of the Table 1 model and what it does from rest (REPRODUCTION.md)."""

    beta: float
    omega: float  # rad/s
    regime: str

    @property
    def params(self) -> rj.RotorParams:
        return rj.RotorParams(beta=self.beta)


#: The regimes of the Table 1 model, each at one point, from rest.
NO_RUB = ModelPoint(0.0, 100.0, "period-1 without contact, far below the first rub")
PARTIAL_RUB = ModelPoint(0.5, 110.0, "quasi-periodic partial rub just above the first rub")
FULL_ANNULAR_RUB = ModelPoint(0.0, 500.0, "period-1 full annular rub, p ≈ 75 µm")
DRY_WHIP = ModelPoint(0.0, 200.0, "backward dry whip, ~30 mm orbit, full-spectrum peak at −3.19ω")
POINTS = {"no_rub": NO_RUB, "partial_rub": PARTIAL_RUB, "full_annular_rub": FULL_ANNULAR_RUB,
          "dry_whip": DRY_WHIP}  # fmt: skip

# --- solver paths ---------------------------------------------------------------------------

#: One setting per solver path (scheme), small enough for the test suite.
SOLVER_PATHS = {
    "smooth_rk4": dict(contact="smooth", samples_per_rev=4, steps_per_rev=128),
    # rtol as recorded (tests/data/solver_paths_before_refactor.json), before the default
    # became 5e-11.
    "smooth_adaptive": dict(
        contact="smooth", adaptive=True, samples_per_rev=16, max_steps=100000, rtol=1e-10
    ),
    "exact_events": dict(contact="exact", samples_per_rev=16),
    "exact_located": dict(contact="exact", adaptive=False, samples_per_rev=4, steps_per_rev=128),
    "paper": dict(contact="paper", samples_per_rev=4, steps_per_rev=128),
    "smooth_then_exact_events": dict(contact="smooth_then_exact", samples_per_rev=32),
    "smooth_then_exact_located": dict(
        contact="smooth_then_exact", adaptive=False, samples_per_rev=4, steps_per_rev=128
    ),
}
#: The scheme each solver path runs (`rotorjax._solver.scheme_for`).
SCHEMES = {
    "smooth_rk4": "FixedRK4",
    "smooth_adaptive": "AdaptiveSmooth",
    "exact_events": "EventExact",
    "exact_located": "LocatedExact",
    "paper": "PaperRK4",
    "smooth_then_exact_events": "TransientThenRecord",
    "smooth_then_exact_located": "TransientThenRecord",
}

# --- compiles -------------------------------------------------------------------------------


class CompileLog:
    """The names of the functions XLA compiles while the context is open (jax.log_compiles),
    from pytest's `caplog`, or with None from a handler of its own (in a module fixture).

    The persistent compilation cache does not hide a compile from this log: JAX logs
    "Compiling <name>" before it looks in the cache.
    """

    def __init__(self, caplog=None):
        self._caplog = caplog

    def __enter__(self):
        self._log = jax.log_compiles(True)
        self._log.__enter__()
        if self._caplog is None:
            self._handler = _Records()
            logging.getLogger().addHandler(self._handler)
            self._records = self._handler.records
        else:
            self._caplog.clear()
            self._level = self._caplog.at_level(logging.WARNING)
            self._level.__enter__()
            self._records = self._caplog.records
        return self

    def __exit__(self, *exc):
        if self._caplog is None:
            logging.getLogger().removeHandler(self._handler)
        else:
            self._level.__exit__(*exc)
        self._log.__exit__(*exc)
        self.names = [
            r.getMessage().split()[1]
            for r in self._records
            if r.getMessage().startswith("Compiling ")
        ]
        return False


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.records = []

    def emit(self, record):
        self.records.append(record)


#: What each study of `python -m studies` writes, in quick mode as in full.
STUDY_FILES = {
    "fig06": ["fig06.png", "fig06.json"]
    + [f"fig06_bifurcation_{s}.{x}" for s in ("default", "calibrated") for x in ("png", "nc")],
    "fig08": ["fig08.png", "fig08.json"],
    "fig09": [f"fig09{p}.{x}" for p in "ab" for x in ("png", "nc")],
    "fig10": [f"fig10{p}.{x}" for p in "ab" for x in ("png", "nc")],
    "fig11": ["fig11.png", "fig11.json"],
    "fig12": [
        f"fig12_{c}_{E}GPa.{x}"
        for c in ("internal", "external")
        for E in (10, 1)
        for x in ("png", "nc")
    ],
    "fig13": ["fig13.png", "fig13.json"],
    "fig14": [f"fig14_{k}MNm.{x}" for k in (2, 200) for x in ("png", "nc")],
    "fig15": ["fig15.png", "fig15.json"],
    "sensitivity_maps": ["sensitivity_maps.png", "sensitivity_maps.json"]
    + [f"sensitivity_max_normal_force_{a}.nc" for a in ("E_coating", "k_s")],
    "ks_design": ["ks_design.png", "ks_design.json"],
    "basins": ["basins_omega.png", "basins_k_s.png", "basins_image.png", "basins.json"],
    "friction": ["friction.png", "friction.json"],
}


def run_studies_quick(names, out: Path) -> dict:
    """`python -m studies NAMES --quick --out OUT` in a fresh process; its summary.

    Not in the test worker: each quick run compiles second-order programs (the
    Neimark-Sacker solve of ks_design alone, about 2 minutes and 5 GB), and in a worker
    that has already compiled hundreds of programs such a compile has been seen to run
    for over 20 minutes at 10 GB. A fresh process also gives the memory back after."""
    subprocess.run([sys.executable, "-m", "studies", *names, "--quick", "--out", str(out)],
                   check=True, capture_output=True, text=True,
                   cwd=Path(__file__).parent.parent)  # fmt: skip
    return json.loads((out / "summary_quick.json").read_text())


def assert_study_wrote_its_files(out, summary, name, summary_key):
    """Study `name` of a quick run into `out` wrote every file it names, and its summary."""
    for file in STUDY_FILES[name]:
        assert (out / file).stat().st_size > 0, file
    assert summary_key(name) in summary


def assert_run_wrote_only_its_files(out, summary, names):
    """A quick run of `names` into `out`: `summary_quick.json` holds `summary`, and the
    folder holds exactly the studies' files and that summary."""
    import json

    assert json.loads((out / "summary_quick.json").read_text()) == json.loads(json.dumps(summary))
    written = {p.name for p in out.iterdir()}
    assert written == {f for name in names for f in STUDY_FILES[name]} | {"summary_quick.json"}
