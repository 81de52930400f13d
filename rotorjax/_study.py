"""Grid studies described in TOML: parsed, normalised and validated before any compute.

A grid-study file has the tables `[axes]` (the grid), `[params]` (fixed `RotorParams`
fields), `[solver]` (`SolverConfig` settings), `[outputs]` and `[run]`; see
`studies/grids/`.
"""

import dataclasses
import difflib
import hashlib
import json
import tomllib
from pathlib import Path

import numpy as np

from ._classify import N_LYAPUNOV
from ._grid import SPECIAL_AXES, check_axes
from ._params import NUMERIC_FIELDS, RotorParams
from ._solver import SOLVER_DEFAULTS, SolverConfig

#: What `[outputs] keep` may list. `status` is always stored.
OUTPUTS = ("poincare", "diagnostics", "rub_form", "lyapunov", "motion")
DEFAULT_OUTPUTS = ("poincare", "diagnostics", "rub_form")
#: The axis of starting states: a count (`rotorjax.initial_states`) or a list of 8-vectors.
IC_AXIS = "ic"
DEFAULT_CHUNK_SIZE = 256

_TOP_KEYS = ("description", "axes", "params", "solver", "outputs", "run")
_OUTPUT_KEYS = ("keep", "n_lyapunov")
_RUN_KEYS = ("chunk_size",)
_RANGE_KEYS = ("start", "stop", "num", "log")


@dataclasses.dataclass(frozen=True, eq=False)
class GridStudy:
    """A validated grid study: the Cartesian product of `axes`, every point one trajectory.

    **Fields:**

    - `text`: the study file's text.
    - `axes`: each dimension name (in file order) to its 1-D values: `omega` (rad/s),
      `E_coating` (Pa, E1 = E2), any numeric `RotorParams` field, and `ic` (indices into
      `initial_states`).
    - `initial_states`: the starting states, shape (n_ics, 8) (m, m/s), or None (rest).
    - `params`: the fixed `RotorParams`.
    - `solver`: every `SolverConfig` setting, as plain values (the file's over the
      defaults).
    - `outputs`, `n_lyapunov`, `chunk_size`, `description`: as in the file.
    """

    text: str
    axes: dict
    initial_states: np.ndarray | None
    params: RotorParams
    solver: dict
    outputs: tuple[str, ...]
    n_lyapunov: int
    chunk_size: int
    description: str = ""

    @classmethod
    def from_toml(cls, text: str, source: str = "study") -> "GridStudy":
        """Parse and validate study text; errors are `ValueError`s naming `source`."""
        return _parse(text, source)

    @property
    def config(self) -> SolverConfig:
        """The `SolverConfig` of every point, resolved."""
        return SolverConfig(**self.solver).resolved()

    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def n_points(self) -> int:
        return int(np.prod(self.shape))

    @property
    def n_chunks(self) -> int:
        return -(-self.n_points // self.chunk_size)

    def settings(self) -> dict:
        """Everything that determines the results, as plain JSON-able values."""
        fields = {n: float(getattr(self.params, n)) for n in NUMERIC_FIELDS}
        fields["k_h_convention"] = self.params.k_h_convention
        fields["friction"] = self.params.friction
        return {
            "axes": {k: v.tolist() for k, v in self.axes.items()},
            "initial_states": None if self.initial_states is None else self.initial_states.tolist(),
            "params": fields,
            "solver": dict(sorted(self.solver.items())),
            "outputs": sorted(self.outputs),
            "n_lyapunov": self.n_lyapunov,
            "chunk_size": self.chunk_size,
        }

    @property
    def digest(self) -> str:
        """SHA-256 of the normalised `settings()`: equal digests mean equal results."""
        text = json.dumps(self.settings(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def load_grid_study(path) -> GridStudy:
    """Read and validate the grid-study file at `path` (TOML); see `GridStudy`."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ValueError(f"cannot read study file {str(path)!r}: {error.strerror}") from None
    return _parse(text, str(path))


# --- parsing -------------------------------------------------------------------------------


def _parse(text, source):
    def fail(message):
        raise ValueError(f"{source}: {message}") from None

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        fail(f"invalid TOML: {error}")
    _check_keys(doc, _TOP_KEYS, "", fail)
    for table in ("axes", "params", "solver", "outputs", "run"):
        if not isinstance(doc.get(table, {}), dict):
            fail(f"[{table}] must be a table")
    description = doc.get("description", "")
    if not isinstance(description, str):
        fail("description must be a string")

    solver = _solver(doc.get("solver", {}), fail)
    outputs, n_lyapunov = _outputs(doc.get("outputs", {}), solver, fail)
    chunk_size = _run(doc.get("run", {}), fail)
    axes_doc = doc.get("axes", {})
    if not axes_doc:
        fail("[axes] is empty: give at least an 'omega' axis (rad/s)")
    params = _params(doc.get("params", {}), axes_doc, fail)

    axes, states = {}, None
    allowed = (*SPECIAL_AXES, IC_AXIS, *NUMERIC_FIELDS)
    for name, spec in axes_doc.items():
        if name not in allowed:
            fail(f"unknown grid axis {name!r}: must be one of {', '.join(allowed)}")
        if name == IC_AXIS:
            states = _initial_states(spec, params, fail)
            axes[name] = np.arange(states.shape[0])
        else:
            axes[name] = _axis_values(name, spec, fail)
    physical = {k: v for k, v in axes.items() if k != IC_AXIS}
    cfg = SolverConfig(**solver)
    try:
        steps = cfg.rk4_steps_to_check(lyapunov="lyapunov" in outputs)
        checked = check_axes(params, physical, rk4_steps=steps)
    except ValueError as error:
        fail(str(error))
    axes = {k: checked.get(k, v) for k, v in axes.items()}
    return GridStudy(
        text=text, axes=axes, initial_states=states, params=params, solver=solver,
        outputs=outputs, n_lyapunov=n_lyapunov, chunk_size=chunk_size, description=description,
    )  # fmt: skip


def _check_keys(table, allowed, where, fail):
    for key in table:
        if key not in allowed:
            near = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            fail(f"unknown key {where + key!r}{hint}: allowed keys are {', '.join(allowed)}")


def _is_number(x):
    return isinstance(x, int | float) and not isinstance(x, bool)


def _is_int(x):
    return isinstance(x, int) and not isinstance(x, bool)


def _solver(table, fail):
    _check_keys(table, tuple(SOLVER_DEFAULTS), "solver.", fail)
    for key, value in table.items():
        default = SOLVER_DEFAULTS[key]
        if key == "adaptive":  # true, false or unset
            ok, kind = isinstance(value, bool), "true or false"
        elif isinstance(default, str):
            ok, kind = isinstance(value, str), "a string"
        elif default is None or isinstance(default, int):
            ok, kind = _is_int(value), "an integer"
        else:
            ok, kind = _is_number(value), "a number"
        if not ok:
            fail(f"solver.{key} = {value!r} is not allowed: must be {kind}")
    solver = {**SOLVER_DEFAULTS, **table}
    try:
        SolverConfig(**solver)  # the same checks `simulate` makes
    except ValueError as error:
        fail(f"solver.{error}")
    return solver


def _outputs(table, solver, fail):
    _check_keys(table, _OUTPUT_KEYS, "outputs.", fail)
    keep = table.get("keep", list(DEFAULT_OUTPUTS))
    if not isinstance(keep, list) or not all(isinstance(k, str) for k in keep):
        fail(f"outputs.keep = {keep!r} is not allowed: must be a list of names")
    for name in keep:
        if name not in OUTPUTS:
            fail(f"unknown output {name!r} in outputs.keep: must be one of {', '.join(OUTPUTS)}")
    outputs = set(keep)
    if "motion" in outputs:
        outputs.add("lyapunov")  # the motion type needs the exponent
        if solver["n_record"] < 2:
            fail(f"outputs 'motion' needs solver.n_record >= 2, got {solver['n_record']}")
    n_lyapunov = table.get("n_lyapunov", N_LYAPUNOV)
    if not _is_int(n_lyapunov) or n_lyapunov < 1:
        fail(f"outputs.n_lyapunov = {n_lyapunov!r} is not allowed: must be an integer >= 1")
    return tuple(name for name in OUTPUTS if name in outputs), n_lyapunov


def _run(table, fail):
    _check_keys(table, _RUN_KEYS, "run.", fail)
    chunk_size = table.get("chunk_size", DEFAULT_CHUNK_SIZE)
    if not _is_int(chunk_size) or chunk_size < 1:
        fail(f"run.chunk_size = {chunk_size!r} is not allowed: must be an integer >= 1")
    return chunk_size


def _params(table, axes, fail):
    allowed = (*NUMERIC_FIELDS, "E_coating", "k_h_convention", "friction")
    _check_keys(table, allowed, "params.", fail)
    swept = set(axes) | ({"E1", "E2"} if "E_coating" in axes else set())
    for key, value in table.items():
        if key in swept or (key == "E_coating" and {"E1", "E2"} & set(axes)):
            fail(f"params.{key} is also set by an axis: give it in one place")
        if key in ("k_h_convention", "friction"):
            if not isinstance(value, str):
                fail(f"params.{key} = {value!r} is not allowed: must be a string")
        elif not _is_number(value):
            fail(f"params.{key} = {value!r} is not allowed: must be a number")
    fields = dict(table)
    if "E_coating" in fields:
        fields["E1"] = fields["E2"] = fields.pop("E_coating")
    try:
        return RotorParams(**fields)
    except ValueError as error:
        fail(str(error))


def _axis_values(name, spec, fail):
    if isinstance(spec, dict):
        _check_keys(spec, _RANGE_KEYS, f"axes.{name}.", fail)
        missing = [k for k in ("start", "stop", "num") if k not in spec]
        if missing:
            fail(f"axes.{name} needs start, stop and num: missing {', '.join(missing)}")
        start, stop, num, log = spec["start"], spec["stop"], spec["num"], spec.get("log", False)
        if not (_is_number(start) and _is_number(stop)):
            fail(f"axes.{name}: start and stop must be numbers, got {start!r} and {stop!r}")
        if not _is_int(num) or num < 1:
            fail(f"axes.{name}.num = {num!r} is not allowed: must be an integer >= 1")
        if not isinstance(log, bool):
            fail(f"axes.{name}.log = {log!r} is not allowed: must be true or false")
        if log and (start <= 0 or stop <= 0):
            fail(f"axes.{name}: a log range needs start and stop > 0, got {start!r}, {stop!r}")
        return (np.geomspace if log else np.linspace)(float(start), float(stop), num)
    if not isinstance(spec, list):
        fail(
            f"axes.{name} = {spec!r} is not allowed: give a list of values or a table "
            "{start, stop, num} (a single fixed value belongs in [params])"
        )
    if not all(_is_number(v) for v in spec):
        fail(f"grid axis {name!r} = {spec!r}: values must be numeric")
    return np.asarray(spec, dtype=float)


def _initial_states(spec, params, fail):
    from ._bifurcation import initial_states

    if _is_int(spec):
        if spec < 1:
            fail(f"axes.ic = {spec} is not allowed: must be an integer >= 1")
        return np.asarray(initial_states(spec, float(params.delta0)))
    ok = isinstance(spec, list) and spec and all(isinstance(s, list) for s in spec)
    if not ok or not all(len(s) == 8 and all(_is_number(v) for v in s) for s in spec):
        fail(
            f"axes.ic = {spec!r} is not allowed: give a number of starting states or a "
            "list of states, each 8 numbers (rotorjax.STATE_NAMES, m and m/s)"
        )
    states = np.asarray(spec, dtype=float)
    if not np.all(np.isfinite(states)):
        fail("axes.ic: starting states must be finite")
    return states
