"""Scripts run in processes forked from a server that has done the heavy imports.

A fresh interpreter spends 7-9 CPU-s on this machine importing torch, scipy, matplotlib, Hydra
and Lightning, and 2-3 s more loading the compiled kernels from numba's cache, before a script
does anything.  A pipeline of scripts (`vehicle_pipeline`) or a test suite that runs them
pays that once a script.  Here a server (`multiprocessing`'s forkserver: a fresh interpreter
started once per process that uses it, which imports `rotorwind.tasks.preload` and then only
forks) does it once; each run is a fork of the server that runs the script file as
`__main__` with its own argv, working directory, environment and output, as
`python scripts/<name>.py ...` would, and exits with the script's status (its atexit
handlers run).  Where there is no fork (not POSIX) the run is a fresh interpreter.
As with any multiprocessing start method but fork, the calling program's main module must be
safe to import (its work under `if __name__ == "__main__":`): the server imports it.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import runpy
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

PRELOAD = ["rotorwind.tasks.preload"]


def _context():
    """The forkserver context with the preload set, or None where there is none."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return None
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def _child(script: str, args: list, cwd: str, env: dict, out, err) -> None:
    """In the forked process: run `script` as __main__, its output to the files out, err
    (None: the server's, i.e. the terminal of the process that started it)."""
    for fd, path in ((1, out), (2, err)):
        if path is not None:
            f = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(f, fd)
            os.close(f)
    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env)
    sys.argv = [script, *args]
    sys.path[0] = str(Path(script).parent)  # as for `python script`: its folder first
    code = 0
    try:
        runpy.run_path(script, run_name="__main__")
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if exc.code is not None and not isinstance(exc.code, int):
            print(exc.code, file=sys.stderr)
    except BaseException:  # noqa: BLE001 - as the interpreter: traceback, status 1
        traceback.print_exc()
        code = 1
    finally:
        _stop_loky()
        atexit._run_exitfuncs()  # the interpreter's exit: multiprocessing's ends with _exit
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(code)


def _stop_loky() -> None:
    """Stop joblib's reusable loky workers (Hydra's joblib launcher) now: in a forked process
    they were otherwise only reaped by their 300 s idle timeout before it could exit."""
    reusable = sys.modules.get("joblib.externals.loky.reusable_executor")
    executor = getattr(reusable, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)


def run(script, args, cwd=".", env=None, timeout: float | None = None, capture: bool = True):
    """`python script args...` in cwd with env (default: this process's): a
    `subprocess.CompletedProcess` (text output if `capture`, else the output goes where the
    server's goes, live), or `subprocess.TimeoutExpired` after `timeout` seconds."""
    script, env = str(Path(script).resolve()), dict(os.environ if env is None else env)
    cmd = [sys.executable, script, *args]
    ctx = _context()
    if ctx is None:
        kw = {"capture_output": True, "text": True} if capture else {}
        return subprocess.run(cmd, cwd=cwd, env=env, timeout=timeout, **kw)
    with tempfile.TemporaryDirectory(prefix="rotorwind-run-") as tmp:
        files = [os.path.join(tmp, n) for n in ("stdout", "stderr")] if capture else [None] * 2
        proc = ctx.Process(target=_child, args=(script, list(args), str(cwd), env, *files))
        proc.start()
        proc.join(timeout)
        if proc.is_alive():
            proc.kill()
            proc.join()
            raise subprocess.TimeoutExpired(cmd, timeout)
        if not capture:
            return subprocess.CompletedProcess(cmd, proc.exitcode)
        out, err = (Path(p).read_text(errors="replace") for p in files)
    return subprocess.CompletedProcess(cmd, proc.exitcode, out, err)
