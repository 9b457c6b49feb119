"""Issue 13.3: a log path that is missing, a directory or unreadable is one line and exit 2."""

from __future__ import annotations

import pathlib

import pytest
from scripts_runner import run_script

from rotorwind.errors import LogFormatError
from rotorwind.flight.logio import read_log
from rotorwind.tasks.common import report_errors


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".parquet"])
def test_missing_file(tmp_path, suffix):
    with pytest.raises(LogFormatError, match="no such file"):
        read_log(tmp_path / f"nope{suffix}")


def test_directory(tmp_path):
    folder = tmp_path / "flight.csv"
    folder.mkdir()
    with pytest.raises(LogFormatError, match="is a directory"):
        read_log(folder)


def test_unreadable(tmp_path, monkeypatch):
    path = tmp_path / "flight.csv"
    path.write_text("time_s\n0\n")
    real_open = pathlib.Path.open

    def refuse(self, *args, **kwargs):  # chmod 000 does not stop root, so refuse the open
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "open", refuse)
    with pytest.raises(LogFormatError, match="cannot be read \\(Permission denied\\)"):
        read_log(path)


def test_report_errors_turns_os_errors_into_one_line(capsys):
    @report_errors
    def task(cfg):
        raise IsADirectoryError(21, "Is a directory", "/tmp/x")

    with pytest.raises(SystemExit) as done:
        task({"verbose": False})
    assert done.value.code == 2
    assert capsys.readouterr().err == "error: /tmp/x: Is a directory\n"
    with pytest.raises(IsADirectoryError):  # verbose: the traceback
        task({"verbose": True})


def test_estimate_script_missing_log(tmp_path):
    out = run_script("estimate", f"log={tmp_path / 'missing.npz'}", f"hydra.run.dir={tmp_path}")
    assert out.returncode == 2, out.stderr[-2000:]
    lines = out.stderr.strip().splitlines()
    assert lines == [f"error: {tmp_path / 'missing.npz'}: no such file (the flight log to read)"]
