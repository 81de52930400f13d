"""The command line's files written by a process of their own.

Importing xarray, h5netcdf and matplotlib takes about 0.7 s of one core, and writing a
dataset needs them only at the end. Forked before JAX's runtime starts, a child process
imports them on the second core while this one still imports, traces and compiles on the
first (the cold README main job's median 8.4 against 9.1 s over six interleaved rounds,
BENCHMARKS.md, session 29); it is then sent what to write, and draws the figures in a
process forked beside the one writing the dataset (`side_by_side`). Where a fork is not
safe or not possible (JAX's backend has started, other Python threads run, not Linux, the
fork fails, or `ROTORJAX_WRITER_PROCESS=off`), the same work runs in this process, its
imports beside XLA (`meanwhile`).
"""

import contextlib
import os
import pickle
import signal
import sys
import threading
import warnings

#: Set to "off" to write in the command's own process.
WRITER_PROCESS_VARIABLE = "ROTORJAX_WRITER_PROCESS"


def import_plotting():
    """Imports what drawing a figure needs (matplotlib's Agg, pyplot, rotorjax's plots)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot

    from .. import _plots  # noqa: F401


def import_writers():
    """Imports what writing a dataset and a figure needs (xarray, netCDF, matplotlib's Agg)."""
    import h5netcdf  # noqa: F401
    import xarray  # noqa: F401

    import_plotting()


def can_fork(environ=os.environ) -> bool:
    """Whether a writer process may be forked now: on Linux, with no other Python thread
    and JAX's backend not started (its threads would not survive a fork), unless
    `ROTORJAX_WRITER_PROCESS=off`."""
    from .._platform import backend_started

    setting = environ.get(WRITER_PROCESS_VARIABLE, "on").strip().lower()
    if setting not in ("on", "off"):
        raise ValueError(
            f"{WRITER_PROCESS_VARIABLE} = {setting!r} is not allowed: must be 'on' or 'off'"
        )
    return (
        setting == "on"
        and sys.platform.startswith("linux")
        and threading.active_count() == 1
        and not backend_started()
    )


@contextlib.contextmanager
def writer_process(prepare, write, *, wanted: bool = True):
    """Within the block, `submit(job)` returns `write(job)`, run in a child process forked
    on entering it (where `can_fork()`, and the fork succeeds), which has run `prepare()`
    (its imports) meanwhile; else in this process, `prepare()` beside XLA (`meanwhile`). The
    child's exception is raised by `submit`. Leaving the block without a `submit` ends
    the child at once. `job` and the result are pickled. Without `wanted` (a command with
    nothing to write) the block gets None, and nothing is forked or imported."""
    from .._program_cache import meanwhile

    if not wanted:
        yield None
        return
    child = _fork(prepare, write)
    if child is None:
        with meanwhile(prepare):
            yield write
        return
    try:
        yield child.submit
    finally:
        child.close()


def side_by_side(here, there):
    """(here(), there()), `there()` run in a process forked beside this one where
    `can_fork()` and the fork succeeds (so in the writer process: the figure drawn while
    the dataset is written, on the core the finished run left idle), else after
    `here()`. `there()`'s exception is raised here; its value is pickled."""
    child = _fork(lambda: None, lambda _: there())
    if child is None:
        return here(), there()
    try:
        child.send(None)
        first = here()
        return first, child.result()
    finally:
        child.close()


def _fork(prepare, write) -> "_Child | None":
    """A `_Child` where `can_fork()` and the fork succeeds, else None (no process to spare:
    the caller works in this one)."""
    if can_fork():
        with contextlib.suppress(OSError):
            return _Child(prepare, write)
    return None


class _Child:
    """A forked child that runs `prepare()`, then `write(job)` on the job it is sent."""

    def __init__(self, prepare, write):
        job_read, self._job_write = os.pipe()
        self._reply_read, reply_write = os.pipe()
        sys.stdout.flush()  # nothing buffered twice
        sys.stderr.flush()
        try:
            with warnings.catch_warnings():
                # Python 3.12+ warns of any other OS thread: here only NumPy's BLAS pool,
                # which shuts down and restarts around a fork (its atfork handlers).
                warnings.filterwarnings("ignore", "This process .* is multi-threaded",
                                        DeprecationWarning)  # fmt: skip
                self._pid = os.fork()
        except OSError:
            for fd in (job_read, self._job_write, self._reply_read, reply_write):
                os.close(fd)
            raise
        if self._pid == 0:  # the child never returns from here
            os.close(self._job_write)
            os.close(self._reply_read)
            _serve(prepare, write, job_read, reply_write)
        os.close(job_read)
        os.close(reply_write)

    def submit(self, job):
        """`write(job)`, from the child."""
        self.send(job)
        return self.result()

    def send(self, job):
        """Send the child its job: it starts `write(job)`."""
        with os.fdopen(self._job_write, "wb") as stream:
            self._job_write = None
            pickle.dump(job, stream, protocol=pickle.HIGHEST_PROTOCOL)

    def result(self):
        """Wait for the child: `write(job)`'s value, or its exception raised here."""
        with os.fdopen(self._reply_read, "rb") as stream:
            self._reply_read = None
            reply = stream.read()
        status = self._wait()
        if not reply:
            raise RuntimeError(f"the writer process ended without writing (status {status})")
        done, value = pickle.loads(reply)
        if not done:
            raise value
        return value

    def close(self):
        """End the child at once, unless it was sent a job, and wait for it: an
        error before the job (bad input) is not held up by the child's imports."""
        if self._job_write is not None and self._pid is not None:
            os.kill(self._pid, signal.SIGTERM)
        for fd in (self._job_write, self._reply_read):
            if fd is not None:
                os.close(fd)
        self._job_write = self._reply_read = None
        self._wait()

    def _wait(self):
        if self._pid is None:
            return None
        _, status = os.waitpid(self._pid, 0)
        self._pid = None
        return os.waitstatus_to_exitcode(status)


def _serve(prepare, write, job_read, reply_write):
    """The child: prepare, read the job, write it, reply; then exit at once (no exit
    handlers, no flushing of what the parent buffered)."""
    code = 1
    try:
        with contextlib.suppress(Exception):
            prepare()  # an import that fails here fails again, and raises, in `write`
        with os.fdopen(job_read, "rb") as stream:
            job = stream.read()
        if job:
            try:
                reply = (True, write(pickle.loads(job)))
            except Exception as error:
                reply = (False, error)
            try:
                message = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:
                message = pickle.dumps((False, RuntimeError(repr(reply[1]))))
            with os.fdopen(reply_write, "wb") as stream:
                stream.write(message)
        code = 0
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
