"""Every notebook runs top to bottom (quick mode is the notebooks' default) and shows what
it says it shows: the numbers it prints are checked against independent values.

The documentation site (mkdocs.yml) is built here too, with `mkdocs build --strict`, from the
same executed notebooks: its Examples are these notebooks, so one execution serves both."""

import argparse
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient

import rotorjax as rj
from rotorjax._cli import build_parser

ROOT = Path(__file__).parent.parent
NOTEBOOKS = {p.stem: p for p in sorted((ROOT / "notebooks").glob("*.ipynb"))}
_EXECUTED = {}


def executed(name, tmp_path_factory):
    """The notebook `name`, executed once per test module."""
    if name not in _EXECUTED:
        notebook = nbformat.read(NOTEBOOKS[name], as_version=4)
        folder = tmp_path_factory.mktemp(name)
        NotebookClient(notebook, timeout=600, kernel_name="python3",
                       resources={"metadata": {"path": str(folder)}}).execute()  # fmt: skip
        _EXECUTED[name] = notebook
    return _EXECUTED[name]


def outputs(notebook, kind):
    """Every output of type `kind` ("error", "stream", "image/png", "text/plain")."""
    found = []
    for cell in notebook.cells:
        for out in cell.get("outputs", []) if cell.cell_type == "code" else []:
            if kind in ("error", "stream") and out.output_type == kind:
                found.append(out.get("text", out.get("evalue", "")))
            elif kind in out.get("data", {}):
                found.append(out["data"][kind])
    return found


def printed(notebook):
    return "".join(outputs(notebook, "stream"))


@pytest.mark.parametrize("name", list(NOTEBOOKS))
def test_notebook_runs_without_errors_and_draws_its_figures(name, tmp_path_factory):
    notebook = executed(name, tmp_path_factory)
    assert outputs(notebook, "error") == []
    code = [c for c in notebook.cells if c.cell_type == "code"]
    drawing = [c for c in code if re.search(r"rj\.plot_|plt\.subplots", c.source)]
    assert drawing
    for cell in drawing:  # each drawing cell shows its figure
        assert any("image/png" in out.get("data", {}) for out in cell.outputs), cell.source


def test_model_notebook_prints_the_derived_model(tmp_path_factory):
    text = printed(executed("01_model_and_contact", tmp_path_factory))
    params = rj.RotorParams(beta=0.5)
    assert f"k_eq = {float(params.k_eq):.6g} N/m" == "k_eq = 984265 N/m"  # SPEC §3, β = 0.5
    assert "k_eq = 984265 N/m" in text
    assert "RotorParams.beta = 1.2 is not allowed" in text
    closed, robust = re.findall(r"(closed form|robust)\s*: \[([^\]]*)\]", text)
    values = [np.array(found[1].split(), float) for found in (closed, robust)]
    np.testing.assert_allclose(*values, rtol=1e-8)
    assert "success partial_rub" in text  # 105 rad/s at β = 0.5: above the first rub


def test_analysis_notebook_finds_the_dry_whip_the_damping_rate_and_a_stable_orbit(
    tmp_path_factory,
):
    text = printed(executed("02_bifurcation_and_classification", tmp_path_factory))
    assert "full_annular_rub whirl: backward" in text  # 200 rad/s from rest: dry whip
    lam, rate = (float(x) for x in re.search(r"lambda = (\S+) 1/s; -c_eq/\(2 m1\) = (\S+)", text)
                 .groups())  # fmt: skip
    params = rj.RotorParams()
    assert rate == pytest.approx(-float(params.c_eq) / (2 * float(params.m1)), abs=1e-3)
    # The finite-time error falls as 1/n: 3.8% at 400 revolutions, so under 35% at 50.
    assert lam < 0 and abs(lam - rate) < 0.35 * abs(rate)
    assert "converged: True stable: True" in text
    moduli = re.search(r"\|multipliers\|: \[([^\]]*)\]", text).group(1).split()
    assert max(float(m) for m in moduli) < 1
    # The synchronous orbit loses stability where it first touches (REPRODUCTION.md row 17).
    losses = re.findall(r"(neimark_sacker|grazing) at (\S+) rad/s: stable (\w+) -> (\w+)", text)
    assert [(kind, after) for kind, _, _, after in losses][:2] == [
        ("neimark_sacker", "False"),
        ("grazing", "False"),
    ]
    assert all(abs(float(value) - 138.13) < 0.1 for _, value, _, _ in losses[:2])


def test_parameter_notebook_finds_the_first_rub_and_calibrates(tmp_path_factory):
    text = printed(executed("03_coating_and_support", tmp_path_factory))
    # The first rub does not depend on k_s (REPRODUCTION.md row 14), the penetration does.
    firsts = re.findall(r"first rub at (\S+) rad/s, max penetration (\S+) µm", text)
    assert [float(w) for w, _ in firsts] == [101.0, 101.0]
    assert float(firsts[0][1]) < float(firsts[1][1])
    before, after = (float(x) for x in re.search(r"max error (\S+)% -> calibrated (\S+)%", text)
                     .groups())  # fmt: skip
    assert before > 40 and after < 2  # REPRODUCTION.md row 16: 49% before, 1.4% after


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The documentation site, built strictly from the executed notebooks: its folder."""
    copies = tmp_path_factory.mktemp("executed")
    for name, path in NOTEBOOKS.items():
        nbformat.write(executed(name, tmp_path_factory), copies / path.name)
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "ROTORJAX_DOCS_NOTEBOOKS": str(copies), "NO_MKDOCS_2_WARNING": "1"}
    build = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
         "-d", str(out)],
        capture_output=True, text=True, env=env, cwd=ROOT,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr[-4000:]
    return out


def anchors(site, page):
    return set(re.findall(r'id="([^"]+)"', (site / page / "index.html").read_text()))


def test_site_renders_every_notebook_with_its_outputs(site):
    for path in NOTEBOOKS.values():
        page = (site / "examples" / path.stem / "index.html").read_text()
        assert "data:image/png;base64" in page, path.name  # a figure the build's run drew


def test_api_reference_documents_every_public_name(site):
    documented = set().union(*(anchors(site, p.relative_to(site).parent)
                               for p in (site / "api").glob("*/index.html")))  # fmt: skip
    missing = []
    for name in (n for n in dir(rj) if not n.startswith("_")):
        value = getattr(rj, name)
        if inspect.ismodule(value):  # a namespace: each of its public names
            missing += [f"{name}.{n}" for n in value.__all__
                        if f"rotorjax.{name}.{n}" not in documented]  # fmt: skip
        elif f"rotorjax.{name}" not in documented:
            missing.append(name)
    assert not missing, f"not in the API reference: {missing}"


def test_cli_reference_shows_every_subcommand_and_option(site):
    page = (site / "cli" / "index.html").read_text()
    sections = dict(re.findall(r'id="rotorjax-([\w-]+)"(.*?)(?=id="rotorjax-|$)', page, re.S))
    (commands,) = [a for a in build_parser()._actions
                   if isinstance(a, argparse._SubParsersAction)]  # fmt: skip
    for name, subparser in commands.choices.items():
        assert name in sections, f"rotorjax {name} is not in the CLI reference"
        for action in subparser._actions:  # -h/--help: said once, at the top of the page
            for option in [] if isinstance(action, argparse._HelpAction) else action.option_strings:
                assert f"<code>{option}</code>" in sections[name], (name, option)
