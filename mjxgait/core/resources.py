"""Where the package's data live: the model XMLs, the sweep configs and the shipped
parameter sets.

A built wheel carries the repository's top-level ``models/`` and ``sweeps/`` folders as
``mjxgait/_assets/models`` and ``mjxgait/_assets/sweeps`` (``pyproject.toml``,
hatchling ``force-include``), found through :mod:`importlib.resources`. An editable or
plain checkout has no ``_assets``: the folders beside the package are used.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

_REPO = Path(__file__).resolve().parents[2]


def asset_dir(name: str) -> Path:
    """Folder ``name`` (``"models"`` or ``"sweeps"``): the installed copy if the package
    carries one, else the repository's. Returned as a filesystem path (wheels install
    unzipped, so the resource is a real folder)."""
    packaged = resources.files("mjxgait").joinpath("_assets", name)
    if packaged.is_dir():
        return Path(str(packaged))
    return _REPO / name


def models_dir() -> Path:
    return asset_dir("models")


def sweeps_dir() -> Path:
    return asset_dir("sweeps")
