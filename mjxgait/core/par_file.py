"""SCONE ``.par`` parameter files: read, check against a :class:`ParamSpec`, write.

Format. This is what spot writes and reads, for tgeijten/spot at
6f7263999de2638eda3070df5fefb646cd1955e1, the ``submodules/spot`` of opensim-org/SCONE
02840feee25d. ``spot/search_point.cpp:104-115`` (operator<<) writes one line per
parameter: the name left-justified to the longest name's width, then a tab, then the
best value, a tab, the mean, a tab, the std and a trailing tab. Numbers are printed with
``std::setprecision(8)``, which is %.8g. ``search_point.cpp:53-79`` (import_values)
reads whitespace-separated ``name value mean std`` and takes the value. SCONE skips names
it does not know. Here an unknown name is an error.
A real file (the regression case ``f0914m.GH2010v7.S10CW.D10/2846_0.518_0.517.par``) looks
like this::

    pelvis_tilt.offset              \\t-0.053292522\\t-0.053325571\\t5.099642e-05\\t
    S00011.hamstrings-pelvis_tilt.KP\\t2.0834793\\t2.0829162\\t0.00079040751\\t

Names. A controller parameter ``N`` maps one to one to our spec name ``prefix + N``. The
default prefix is ``scone.``, as in :mod:`mjxgait.spinal.scone_gait`. The lines
``<dof>.offset``, with ``<dof>`` a coordinate of the model, are initial-state offsets
(SCONE ``initial_state_offset``, sconeopensim3/ModelOpenSim3.cpp:204-216 at 02840feee25d).
They are returned apart from the controller values (:func:`split_par`); no controller
spec holds them.

Checks. Each one raises :class:`~mjxgait.core.params.ParamError`, one line naming the file
and the offending name(s); the CLIs print it as one ``error:`` line. A malformed line (not
exactly 4 fields, or a field that is not a number) names its line number. A non-finite
number, a repeated name, an unknown name, a missing free parameter and a value out of
bounds are errors too.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from mjxgait.core.errors import ConfigWarning
from mjxgait.core.params import ParamError, ParamSpec

DEFAULT_PREFIX = "scone."
#: Human0914.osim / H0918 coordinates: the ``<dof>.offset`` names a .par may carry.
STATE_DOFS: tuple[str, ...] = (
    "pelvis_tilt", "pelvis_tx", "pelvis_ty", "hip_flexion_r", "knee_angle_r", "ankle_angle_r",
    "hip_flexion_l", "knee_angle_l", "ankle_angle_l", "lumbar_extension")
OFFSET_SUFFIX = ".offset"


@dataclass(frozen=True)
class ParEntry:
    """One line of a .par file: name, best value, mean, std (spot's columns)."""

    name: str
    value: float
    mean: float
    std: float


def _short(names: list[str], n: int = 8) -> str:
    return ", ".join(names[:n]) + (f" ... ({len(names)} in all)" if len(names) > n else "")


def parse_par(text: str, source: str = "<text>") -> tuple[ParEntry, ...]:
    """Entries of a .par text, in file order. Blank lines are skipped; every other line must
    be ``name value mean std`` (whitespace-separated, finite numbers); names unique."""
    out: list[ParEntry] = []
    seen: set[str] = set()
    for i, line in enumerate(text.splitlines(), 1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 4:
            raise ParamError(f"parameter file {source}: line {i} is malformed: expected 'name value mean std', "
                             f"got {len(fields)} field(s): {line.strip()[:80]!r}")
        name, *nums = fields
        vals = []
        for col, x in zip(("value", "mean", "std"), nums):
            try:
                v = float(x)
            except ValueError:
                raise ParamError(f"parameter file {source}: line {i} is malformed: {col} of {name!r} "
                                 f"is not a number: {x!r}") from None
            if not math.isfinite(v):
                raise ParamError(f"parameter file {source}: line {i}: {col} of {name!r} is not finite: {x}")
            vals.append(v)
        if name in seen:
            raise ParamError(f"parameter file {source}: line {i}: parameter {name!r} appears twice")
        seen.add(name)
        out.append(ParEntry(name, *vals))
    if not out:
        raise ParamError(f"parameter file {source}: no parameters")
    return tuple(out)


def read_par(path: str | Path) -> tuple[ParEntry, ...]:
    """:func:`parse_par` of the file ``path`` (ParamError if it does not exist)."""
    path = Path(path)
    if not path.is_file():
        raise ParamError(f"parameter file not found: {path}")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ParamError(f"parameter file {path} is not a text file") from None
    return parse_par(text, str(path))


def format_par(entries: Iterable[ParEntry]) -> str:
    """SCONE's layout (spot search_point.cpp:104-115): name padded to the longest, tab,
    then value, mean, std at 8 significant digits, each followed by a tab."""
    entries = list(entries)
    w = max((len(e.name) for e in entries), default=0)
    return "".join(f"{e.name:<{w}}\t{e.value:.8g}\t{e.mean:.8g}\t{e.std:.8g}\t\n" for e in entries)


def write_par(path: str | Path, entries: Iterable[ParEntry]) -> Path:
    """Write ``entries`` as a .par file (:func:`format_par`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(format_par(entries))
    return path


def split_par(entries: Iterable[ParEntry], spec: ParamSpec, *, prefix: str = DEFAULT_PREFIX,
              state_dofs: Iterable[str] = STATE_DOFS, source: str = "<entries>"
              ) -> tuple[dict[str, float], dict[str, float]]:
    """({our spec name: value}, {dof: initial-state offset}) of ``entries``. Raises
    ParamError when a name is neither ``prefix``-mapped into ``spec`` nor a ``<dof>.offset``
    (unknown), or when a free parameter of ``spec`` under ``prefix`` has no line
    (missing)."""
    dofs = set(state_dofs)
    values: dict[str, float] = {}
    offsets: dict[str, float] = {}
    unknown: list[str] = []
    for e in entries:
        ours = prefix + e.name
        if ours in spec:
            values[ours] = e.value
        elif e.name.endswith(OFFSET_SUFFIX) and e.name[:-len(OFFSET_SUFFIX)] in dofs:
            offsets[e.name[:-len(OFFSET_SUFFIX)]] = e.value
        else:
            unknown.append(e.name)
    mapped = [n for n in spec.names if n.startswith(prefix)]
    if unknown:
        hint = (f"; this controller has no {prefix}* parameters (a SCONE .par needs "
                f"controller.arch = \"scone_gait\")" if not mapped else "")
        raise ParamError(f"parameter file {source}: {len(unknown)} unknown parameter name(s): "
                         f"{_short(unknown)}{hint}")
    missing = [n[len(prefix):] for n in spec.free_names if n.startswith(prefix) and n not in values]
    if missing or not mapped:
        what = _short(missing) if missing else f"the controller has no {prefix}* parameters"
        raise ParamError(f"parameter file {source}: {len(missing)} missing parameter name(s): {what}")
    return values, offsets


def load_par_values(spec: ParamSpec, path: str | Path, *, prefix: str = DEFAULT_PREFIX,
                    state_dofs: Iterable[str] = STATE_DOFS) -> tuple[np.ndarray, dict[str, float]]:
    """(free vector (n_free,) float32, {dof: offset}) from a .par file, checked against
    ``spec`` (:func:`split_par`, then :meth:`ParamSpec.from_dict`'s bounds)."""
    values, offsets = split_par(read_par(path), spec, prefix=prefix, state_dofs=state_dofs, source=str(path))
    fixed = [n for n in values if not spec.params[spec.index(n)].free
             and not math.isclose(values[n], spec.params[spec.index(n)].default, rel_tol=1e-6, abs_tol=1e-9)]
    if fixed:
        warnings.warn(f"parameter file {path} sets {len(fixed)} parameter(s) that this config keeps fixed, "
                      f"their values are not used: {_short([n[len(prefix):] for n in fixed])}",
                      ConfigWarning, stacklevel=3)
    try:
        theta = spec.from_dict(values, allow_missing=True, check_bounds=True)
    except ParamError as e:
        raise ParamError(f"parameter file {path}: {e}") from None
    return theta, offsets


def load_par(spec: ParamSpec, path: str | Path, *, prefix: str = DEFAULT_PREFIX,
             state_dofs: Iterable[str] = STATE_DOFS, warn_offsets: bool = True) -> np.ndarray:
    """Free vector (n_free,) of ``spec`` from a SCONE .par file. This is the ``.par`` branch
    of ``simulate --params`` (:func:`mjxgait.cli.common.load_params`). The file's
    initial-state offsets are not controller parameters, so they are not applied here;
    with ``warn_offsets`` a ConfigWarning names them."""
    theta, offsets = load_par_values(spec, path, prefix=prefix, state_dofs=state_dofs)
    if offsets and warn_offsets:
        warnings.warn(f"parameter file {path}: {len(offsets)} initial-state offset(s) "
                      f"({_short([d + OFFSET_SUFFIX for d in offsets], 4)}) are not controller parameters "
                      "and are not applied by --params", ConfigWarning, stacklevel=2)
    return theta


def spec_entries(spec: ParamSpec, theta, *, prefix: str = DEFAULT_PREFIX,
                 mean: Mapping[str, float] | None = None, std: Mapping[str, float] | None = None,
                 offsets: Mapping[str, float] | None = None) -> tuple[ParEntry, ...]:
    """.par entries of the free parameters of ``spec`` under ``prefix`` at ``theta``
    (n_free,). The initial-state ``offsets`` come first, as SCONE writes them. The mean
    defaults to the value; std defaults to 0, or to the given ``std`` (both keyed by our
    names)."""
    full = spec.to_dict(np.asarray(theta, np.float32))
    out = [ParEntry(f"{d}{OFFSET_SUFFIX}", float(v), float(v), 0.0) for d, v in (offsets or {}).items()]
    for n in spec.free_names:
        if n.startswith(prefix):
            v = full[n]
            out.append(ParEntry(n[len(prefix):], v, float((mean or {}).get(n, v)), float((std or {}).get(n, 0.0))))
    return tuple(out)


def save_par(spec: ParamSpec, path: str | Path, theta, **kw) -> Path:
    """Write the free parameters of ``spec`` at ``theta`` as a .par file (:func:`spec_entries`)."""
    return write_par(path, spec_entries(spec, theta, **kw))
