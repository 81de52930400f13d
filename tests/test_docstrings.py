"""Every public function and class documents each of its arguments (classes: their fields).

The public API is what `rotorjax` re-exports (functions and classes defined in rotorjax) and
every function in `rotorjax.equations.__all__`. Each must have its own docstring naming every
argument as `name` (functions: every parameter but `self` and `*args`/`**kwargs`; classes:
every public dataclass field). Only signatures and docstrings are inspected: nothing compiles.
"""

import dataclasses
import inspect
from pathlib import Path

import griffe
import pytest

import rotorjax
import rotorjax.equations

_VARIADIC = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)


def _target(obj):
    """The rotorjax function or class behind a public name; None for anything else."""
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        if not (callable(obj) and hasattr(obj, "__wrapped__")):  # e.g. `equinox.filter_jit`
            return None
        obj = inspect.unwrap(obj)
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        return None
    return obj if getattr(obj, "__module__", "").startswith("rotorjax") else None


def _public_objects() -> dict:
    objects = {}
    for name in dir(rotorjax):
        if not name.startswith("_") and (target := _target(getattr(rotorjax, name))):
            objects[name] = target
    for name in rotorjax.equations.__all__:
        if target := _target(getattr(rotorjax.equations, name)):
            objects[f"equations.{name}"] = target
    return objects


PUBLIC = _public_objects()


def _own_docstring(target) -> str | None:
    """The object's own docstring: not inherited, not dataclasses' generated `Name(...)`."""
    doc = target.__dict__.get("__doc__") if inspect.isclass(target) else target.__doc__
    if not doc or not doc.strip():
        return None
    if inspect.isclass(target) and doc.startswith(f"{target.__name__}(") and "\n" not in doc:
        return None
    return doc


def _names_to_document(target) -> list[str]:
    if inspect.isclass(target):
        if dataclasses.is_dataclass(target):
            return [f.name for f in dataclasses.fields(target) if not f.name.startswith("_")]
        if "__init__" not in vars(target):
            return []  # e.g. a warning class: nothing to document but itself
        target = target.__init__
    parameters = inspect.signature(target).parameters.values()
    return [
        p.name
        for p in parameters
        if p.kind not in _VARIADIC and p.name != "self" and not p.name.startswith("_")
    ]


def test_public_objects_found():
    """The walk over the API finds functions, jitted functions, classes and equations."""
    for name in ("simulate", "classify", "RotorParams", "Solution", "SolverConfig",
                 "equations.normal_force", "equations.vector_field"):  # fmt: skip
        assert name in PUBLIC, f"{name} was not found among the public objects"
    assert "equations.CHI" not in PUBLIC and "STATE_NAMES" not in PUBLIC


@pytest.mark.parametrize("name", sorted(PUBLIC))
def test_docstring_names_every_argument(name):
    target = PUBLIC[name]
    where = f"{name} ({target.__module__})"
    doc = _own_docstring(target)
    assert doc is not None, f"{where} has no docstring"
    missing = [n for n in _names_to_document(target) if f"`{n}`" not in doc]
    assert not missing, f"{where}: the docstring does not name {', '.join(missing)}"


def test_every_public_constant_has_a_docstring_the_reference_can_show():
    """The API reference reads the source (griffe): a constant's docstring is the string
    right after its assignment, a `#:` comment is not seen."""
    package = griffe.load("rotorjax", search_paths=[str(Path(__file__).parent.parent)])
    names = [n for n in dir(rotorjax) if not n.startswith("_")]
    names += [f"equations.{n}" for n in rotorjax.equations.__all__]
    names = [n for n in names if n not in PUBLIC]  # functions and classes: tested above
    undocumented = []
    for name in names:
        member = package[name]
        target = member.final_target if member.is_alias else member
        if target.is_attribute and not target.docstring:
            undocumented.append(name)
    assert "STATE_NAMES" in names and "equations.CHI" in names
    assert not undocumented, f"no docstring: {undocumented}"
