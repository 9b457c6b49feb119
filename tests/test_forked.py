"""Scripts run forked from the preloaded server (`rotorwind.tasks.forked`) as a fresh
interpreter runs them: argv, working directory, environment, output, exit status, atexit
handlers, a traceback on an exception, the timeout."""

from __future__ import annotations

import subprocess
import sys

import pytest

from rotorwind.tasks import forked

SCRIPT = """
import atexit, os, sys
atexit.register(lambda: print("atexit ran", flush=True))
print("argv", sys.argv[1:], "cwd", os.getcwd(), "env", os.environ.get("ROTORWIND_T"))
print("path0", sys.path[0])
print("to stderr", file=sys.stderr)
mode = sys.argv[1]
if mode == "raise":
    raise ValueError("boom")
if mode == "sleep":
    import time
    time.sleep(60)
if __name__ == "__main__":
    sys.exit(int(sys.argv[2]))
"""


@pytest.fixture()
def script(tmp_path):
    path = tmp_path / "bin" / "s.py"
    path.parent.mkdir()
    path.write_text(SCRIPT)
    return path


def test_a_forked_script_sees_what_a_fresh_interpreter_sees(script, tmp_path):
    env = {"ROTORWIND_T": "x y", "PATH": "/usr/bin"}
    r = forked.run(script, ["exit", "3"], cwd=tmp_path, env=env, timeout=120)
    fresh = subprocess.run(
        [sys.executable, str(script), "exit", "3"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
    )
    assert r.returncode == fresh.returncode == 3
    assert r.stdout == fresh.stdout and r.stderr == fresh.stderr
    assert "argv ['exit', '3']" in r.stdout and f"cwd {tmp_path}" in r.stdout
    assert "env x y" in r.stdout and f"path0 {script.parent}" in r.stdout
    assert r.stdout.endswith("atexit ran\n") and r.stderr == "to stderr\n"


def test_an_exception_gives_its_traceback_and_status_1(script, tmp_path):
    r = forked.run(script, ["raise"], cwd=tmp_path, timeout=120)
    assert r.returncode == 1
    assert "ValueError: boom" in r.stderr and "Traceback" in r.stderr
    assert "atexit ran" in r.stdout


def test_the_timeout_kills_the_run(script, tmp_path):
    with pytest.raises(subprocess.TimeoutExpired):
        forked.run(script, ["sleep"], cwd=tmp_path, timeout=2)
