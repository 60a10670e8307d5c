"""The live commands as child processes: what a script of a whole experiment runs.

A lab's experiment is ``bcicore calibrate``, ``bcicore session`` and (without a cap)
``bcicore virtual-subject`` side by side, the page's address handed over through
``--url-file``. A script of several subjects (``examples/live_experiment.py``) or a test
of the whole chain (``tests/test_live_e2e.py``) starts them as the lab does::

    from bcicore.live.processes import start_command, page_address, stop_command

    cal = start_command(["calibrate", "--out", "runs/s01", "--url-file", "page.url",
                         "--port", "0"], log=Path("runs/cal.log"))
    try:
        url = page_address(Path("page.url"), cal, timeout=120)   # open it in a browser
        cal.wait()
    finally:
        stop_command(cal)

Each child runs this Python and this bcicore (its folder first on ``PYTHONPATH`` unless
it is a site folder the child has anyway), with one OpenMP thread: the commands share the
machine with each other and the browser, and the live loop must not wait for a BLAS pool.
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..errors import BcicoreError

__all__ = ["start_command", "page_address", "stop_command"]

# ``bcicore.cli``'s entry point as ``-c``: the console script need not be installed
_MAIN = "import sys; from bcicore.cli import main; sys.exit(main(sys.argv[1:]))"


def _child_env(extra: Mapping[str, str] | None) -> dict[str, str]:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    here = Path(__file__).resolve().parents[2]  # the folder holding the bcicore package
    # getattr: a virtualenv's older site module may lack getsitepackages
    folders = [*getattr(site, "getsitepackages", list)(), site.getusersitepackages()]
    sites = {Path(p).resolve() for p in folders}
    if here not in sites:  # a source tree: the child imports the same bcicore
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(here), os.environ.get("PYTHONPATH", "")) if p)
    env.update(extra or {})
    return env


def start_command(argv: Sequence[str], log: str | Path,
                  env: Mapping[str, str] | None = None) -> subprocess.Popen:
    """``bcicore ARGV`` as a child process, its stdout and stderr written to ``log``.

    ``env`` adds to (or overrides) the child's environment.
    """
    with Path(log).open("w") as out:  # the child holds its own copy of the descriptor
        return subprocess.Popen([sys.executable, "-c", _MAIN, *map(str, argv)],
                                env=_child_env(env), stdout=out, stderr=subprocess.STDOUT)


def page_address(url_file: str | Path, proc: subprocess.Popen, timeout: float = 180.0,
                 poll: float = 0.2) -> str:
    """The page address (with its token) ``proc`` writes to its ``--url-file``, once there.

    Raises
    ------
    BcicoreError
        When ``proc`` exits before writing it, or ``timeout`` s pass without it.
    """
    path = Path(url_file)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            text = path.read_text().strip()
        except OSError:  # not written yet (the commands replace it atomically)
            text = ""
        if text:
            return text
        if proc.poll() is not None:
            raise BcicoreError(f"the command exited with status {proc.returncode} before "
                               f"writing its page address to {path}")
        time.sleep(poll)
    raise BcicoreError(f"no page address in {path} after {timeout:g} s")


def stop_command(proc: subprocess.Popen, grace: float = 20.0) -> None:
    """End ``proc`` if it still runs: SIGTERM, then SIGKILL after ``grace`` s (a
    recording stays readable either way: it is written as it arrives)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
