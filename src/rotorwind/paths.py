"""Where the shipped configs and checkpoints live (repository layout, editable install)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONF_DIR = ROOT / "conf"
CHECKPOINT_DIR = ROOT / "checkpoints"
