"""Typed access to plain config mappings with errors that name the offending key."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .errors import ConfigError


def to_plain(cfg: Any) -> Any:
    """OmegaConf/DictConfig -> plain dicts and lists (the physics never imports Hydra)."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    if isinstance(cfg, DictConfig | ListConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def get(cfg: Mapping, key: str, prefix: str = "") -> Any:
    if not isinstance(cfg, Mapping) or key not in cfg:
        raise ConfigError(f"{prefix}{key}", "missing")
    return cfg[key]


_REQUIRED = object()


def no_unknown(cfg: Mapping, known, prefix: str = "") -> None:
    """ConfigError naming the first key of cfg not in `known` (a misspelt or renamed key is
    otherwise read as absent, and its default used without a word)."""
    extra = sorted(set(cfg) - set(known)) if isinstance(cfg, Mapping) else []
    if extra:
        raise ConfigError(f"{prefix}{extra[0]}", f"unknown key; known: {sorted(known)}")


def choice(cfg: Mapping, key: str, allowed, prefix: str = "", default=_REQUIRED) -> str:
    """cfg[key] as a string, one of `allowed` (a missing key: `default`, or an error without
    one); ConfigError names the key."""
    if default is not _REQUIRED and isinstance(cfg, Mapping) and key not in cfg:
        value = str(default)
    else:
        value = str(get(cfg, key, prefix))
    if value not in allowed:
        raise ConfigError(f"{prefix}{key}", f"unknown {value!r}; one of {tuple(allowed)}")
    return value


def check_number(
    name: str, value: Any, lo: float | None = None, hi: float | None = None, strict_lo=False
) -> float:
    """A finite real number within [lo, hi] (or (lo, hi] when strict_lo)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(name, f"expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(name, f"must be finite, got {value}")
    if lo is not None and (value < lo or (strict_lo and value == lo)):
        raise ConfigError(name, f"must be {'>' if strict_lo else '>='} {lo}, got {value}")
    if hi is not None and value > hi:
        raise ConfigError(name, f"must be <= {hi}, got {value}")
    return value


def number(cfg: Mapping, key: str, prefix: str = "", **limits) -> float:
    return check_number(f"{prefix}{key}", get(cfg, key, prefix), **limits)


def positive(cfg: Mapping, key: str, prefix: str = "") -> float:
    return number(cfg, key, prefix, lo=0.0, strict_lo=True)


def vector(cfg: Mapping, key: str, n: int, prefix: str = "", **limits) -> tuple[float, ...]:
    name = f"{prefix}{key}"
    value = get(cfg, key, prefix)
    if not isinstance(value, list | tuple) or len(value) != n:
        raise ConfigError(name, f"expected a list of {n} numbers, got {value!r}")
    return tuple(check_number(f"{name}[{i}]", v, **limits) for i, v in enumerate(value))
