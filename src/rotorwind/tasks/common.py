"""What every entry point shares: error reporting, torch threads, output folders."""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

import torch

from ..errors import RotorwindError


def setup_torch(threads: int = 1) -> None:
    """Single-threaded torch: every op here is tiny, and a second thread only adds sync cost."""
    torch.set_num_threads(threads)
    torch.set_default_dtype(torch.float64)


def output_dir(default: str | os.PathLike | None = None) -> Path:
    """The Hydra run directory when called under Hydra, else `default`."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except (ImportError, ValueError):
        if default is None:
            raise RotorwindError("no output directory: run under Hydra or pass out_dir") from None
        return Path(default)


def report_errors(fn):
    """Turn the project's errors, and file errors (a path that is missing, a directory or
    unreadable), into one message and exit status 2 (traceback if verbose)."""

    @functools.wraps(fn)
    def wrapper(cfg):
        try:
            return fn(cfg)
        except (RotorwindError, OSError) as exc:
            if cfg.get("verbose", False):
                raise
            print(f"error: {_one_line(exc)}", file=sys.stderr)
            sys.exit(2)

    return wrapper


def _one_line(exc: BaseException) -> str:
    """The message on one line; an OSError as 'path: reason' (e.g. 'x.npz: Permission denied')."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc)
