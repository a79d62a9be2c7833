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


def is_model_path(name_or_path: str | Path) -> bool:
    """True if a config's ``model`` value names a file (``*.xml``, an absolute path or one
    with a folder), False if it is a name of the package's ``models/`` folder."""
    p = Path(name_or_path)
    return p.suffix == ".xml" or p.is_absolute() or len(p.parts) > 1


def model_path(name_or_path: str | Path) -> Path:
    """The XML file of a model: a name (``gait2d``) -> ``models/<name>.xml`` of
    :func:`models_dir`, a path (:func:`is_model_path`) as it is. Raises FileNotFoundError
    naming the known models if the file does not exist."""
    path = Path(name_or_path) if is_model_path(name_or_path) else models_dir() / f"{name_or_path}.xml"
    if not path.is_file():
        known = sorted(x.stem for x in models_dir().glob("*.xml"))
        raise FileNotFoundError(f"model file not found: {path} (known model names: {known}; "
                                f"gait2d is built by scripts/build_gait2d.py, gait2d_walk by its --walk)")
    return path


def model_record(name_or_path: str | Path) -> str:
    """How a run records its model (``summary.json["model"]``): a name of ``models/`` as it
    is (``gait2d_walk``), a file path made absolute."""
    return str(Path(name_or_path).absolute()) if is_model_path(name_or_path) else str(name_or_path)
