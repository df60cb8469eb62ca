"""TOML configuration loading."""
from __future__ import annotations

import tomllib
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


def load_config(path) -> dict:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"config {path} not found")
    with open(path, "rb") as fh:
        cfg = tomllib.load(fh)
    cfg["_path"] = str(path)
    return cfg


def repo_path(p) -> Path:
    """Resolve a config path relative to the repository root (absolute paths stay)."""
    p = Path(p)
    return p if p.is_absolute() else REPO_ROOT / p


def load_splits(path=None) -> dict:
    path = Path(path) if path else REPO_ROOT / "training" / "splits.toml"
    with open(path, "rb") as fh:
        s = tomllib.load(fh)
    ev, tr = set(s["evaluation"]["meshes"]), set(s["training"]["meshes"])
    if ev & tr:
        raise ValueError(f"splits.toml: meshes in both splits: {sorted(ev & tr)}")
    return s
