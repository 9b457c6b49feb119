"""Where the shipped configs and networks live, and how a named config is found.

The repository's top-level conf/ and checkpoints/ are installed as the packages rotorwind.conf
and rotorwind.checkpoints (pyproject.toml: package-dir), so a wheel and an editable checkout find
them the same way, through importlib.resources: nothing here depends on the source tree.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from .errors import ConfigError

CONF_PACKAGE = "rotorwind.conf"
#: Hydra's config_path of scripts/*.py (and the search path outside a running Hydra app).
CONF_SEARCH_PATH = f"pkg://{CONF_PACKAGE}"
CHECKPOINT_PACKAGE = "rotorwind.checkpoints"


def _package_dir(package: str) -> Path:
    try:
        return Path(str(files(package)))
    except ModuleNotFoundError as exc:  # an editable install made before the package-dir mapping
        raise ImportError(
            f"{package} is not importable: reinstall rotorwind (`pip install -e .` or the wheel)"
        ) from exc


CONF_DIR = _package_dir(CONF_PACKAGE)
CHECKPOINT_DIR = _package_dir(CHECKPOINT_PACKAGE)
#: The source checkout (scripts/, tests/) of an editable install, for the tests that run
#: scripts/*.py; never used to find configs or checkpoints (an installed wheel has no such tree).
ROOT = Path(__file__).resolve().parents[2]


def config_search_path() -> list[str]:
    """The running Hydra app's config search path as URLs (its `hydra.searchpath` included).

    Outside a Hydra app: the shipped configs only.
    """
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return [CONF_SEARCH_PATH]
    return [f"{s.schema}://{s.path}" for s in HydraConfig.get().runtime.config_sources]


def load_group_option(group: str, name: str, key: str, search_path=None) -> dict:
    """`group/name.yaml` as a plain dict, from the first search-path entry that has it.

    Hydra's own order (the app's configs, then each `hydra.searchpath` entry), so a script finds
    a user's `DIR/group/name.yaml` exactly as its defaults list would.  search_path: URLs
    (default: `config_search_path()`).  key names the config entry in the error.
    """
    from hydra._internal.config_repository import ConfigRepository
    from hydra._internal.config_search_path_impl import ConfigSearchPathImpl
    from hydra.core.plugins import Plugins
    from omegaconf import OmegaConf

    Plugins.instance()  # registers the file://, pkg:// and structured:// sources (no-op in an app)
    csp = ConfigSearchPathImpl()
    for url in config_search_path() if search_path is None else search_path:
        csp.append(provider="rotorwind", path=url)
    repo = ConfigRepository(csp)
    found = repo.load_config(f"{group}/{name}") if isinstance(name, str) and name else None
    if found is None:
        known = repo.get_group_options(group)
        raise ConfigError(
            key,
            f"unknown {group} {name!r}; available: {known}.  One of your own: write "
            f"DIR/{group}/{name}.yaml and pass hydra.searchpath=[file://DIR]",
        )
    return OmegaConf.to_container(found.config, resolve=True)
