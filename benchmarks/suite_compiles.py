"""Which programs the test suite compiles, and how long XLA takes for each:
`python -m benchmarks.suite_compiles [--log-dir DIR] [pytest arguments]`.

It runs the README's test command (`python -m pytest -q`, both workers) with JAX's compile
log on and this module as a pytest plugin: every worker writes each "Finished XLA
compilation" line, with the test that was running, to `DIR/<pid>.tsv`. The persistent
compilation cache is a new, empty folder, as on a clean CI machine. Then it prints the XLA
time summed by test file and by program name, and the longest compiles. Programs compiled
in subprocesses (the studies' quick runs, the notebooks, the command-line runs in their own
processes) are not in the workers' logs.
"""

import argparse
import collections
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .cli_startup import XLA_COMPILE_LOG

_LOG_DIR = "ROTORJAX_SUITE_COMPILES_DIR"
_current_test = ["(collection)"]


class _CompileLines(logging.Handler):
    def __init__(self, file):
        super().__init__(logging.DEBUG)
        self._file = file

    def emit(self, record):
        message = record.getMessage()
        if XLA_COMPILE_LOG.match(message):
            self._file.write(f"{time.time():.1f}\t{_current_test[0]}\t{message}\n")
            self._file.flush()


def pytest_configure(config):
    folder = os.environ.get(_LOG_DIR)
    if folder:
        file = open(Path(folder) / f"{os.getpid()}.tsv", "a")  # open for the session
        logging.getLogger("jax").addHandler(_CompileLines(file))


def pytest_runtest_setup(item):
    _current_test[0] = item.nodeid


def read(folder: Path) -> list[tuple[float, str, str]]:
    """(XLA seconds, program name, test id) of every compile logged in `folder`."""
    rows = []
    for path in folder.glob("*.tsv"):
        for line in path.read_text().splitlines():
            _, test, message = line.split("\t", 2)
            match = XLA_COMPILE_LOG.match(message)
            rows.append((float(match["seconds"]), match["program"], test))
    return rows


def report(rows, top=25) -> str:
    by_file, by_name = collections.Counter(), collections.defaultdict(list)
    for seconds, name, test in rows:
        by_file[test.split("::")[0]] += seconds
        by_name[name].append(seconds)
    lines = [f"{len(rows)} programs, {sum(r[0] for r in rows):.1f} s of XLA compile", "",
             "| test file | XLA (s) |", "|---|---|"]  # fmt: skip
    lines += [f"| {f} | {s:.1f} |" for f, s in by_file.most_common(top)]
    lines += ["", "| program | compiles | XLA (s) |", "|---|---|---|"]
    ranked = sorted(by_name.items(), key=lambda item: -sum(item[1]))[:top]
    lines += [f"| {name} | {len(times)} | {sum(times):.1f} |" for name, times in ranked]
    lines += ["", "| XLA (s) | program | test |", "|---|---|---|"]
    lines += [f"| {s:.1f} | {name} | {test} |" for s, name, test in sorted(rows)[::-1][:top]]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log-dir", type=Path, default=None, help="keep the logs here")
    args, pytest_args = parser.parse_known_args(argv)
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory(prefix="rotorjax-suite-") as scratch:
        folder = args.log_dir or Path(scratch) / "logs"
        folder.mkdir(parents=True, exist_ok=True)
        path = os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])
        cache = str(Path(scratch) / "xla-cache")
        env = dict(os.environ, JAX_LOG_COMPILES="1", JAX_COMPILATION_CACHE_DIR=cache,
                   PYTHONPATH=path, **{_LOG_DIR: str(folder)})  # fmt: skip
        command = [sys.executable, "-m", "pytest", "-q", "-p", "benchmarks.suite_compiles"]
        run = subprocess.run([*command, *pytest_args], cwd=root, env=env)
        print(report(read(folder)))
    return run.returncode


if __name__ == "__main__":
    sys.exit(main())
