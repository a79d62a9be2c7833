"""Named, bounded parameters flattened into one vector (as SCONE's named parameters and
evosax's ravel do).

A :class:`ParamSpec` is an ordered tuple of :class:`Param` entries with hierarchical names
(``hip1.pf.alpha``). The optimiser sees only the *free* entries as one flat vector
``theta`` of shape ``(n_free,)``; the controller receives the *full* vector
``p`` of shape ``(n_all,)`` (free values scattered over the fixed defaults) via
:meth:`ParamSpec.expand`. Both conversions are pure JAX and jit/vmap safe.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable, Iterator, Mapping

import jax.numpy as jnp
import numpy as np


class ParamError(ValueError):
    """A parameter file or mapping does not match its ParamSpec."""


@dataclass(frozen=True)
class Param:
    """One named scalar parameter: default value, bounds (inclusive), free or fixed."""

    name: str
    default: float
    lower: float
    upper: float
    free: bool = True
    doc: str = ""

    def __post_init__(self):
        if not (math.isfinite(self.default) and math.isfinite(self.lower) and math.isfinite(self.upper)):
            raise ParamError(f"{self.name}: default and bounds must be finite")
        if not self.lower <= self.default <= self.upper:
            raise ParamError(f"{self.name}: default {self.default} outside [{self.lower}, {self.upper}]")


@dataclass(frozen=True)
class ParamSpec:
    """Ordered set of named parameters. Hashable, so it can be a static jit argument."""

    params: tuple[Param, ...]
    _index: dict = field(default=None, compare=False, hash=False, repr=False)

    def __post_init__(self):
        names = [p.name for p in self.params]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ParamError(f"duplicate parameter names: {sorted(dup)}")
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(names)})

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_entries(cls, entries: Iterable[Param]) -> "ParamSpec":
        return cls(tuple(entries))

    def __add__(self, other: "ParamSpec") -> "ParamSpec":
        return ParamSpec(self.params + other.params)

    def with_fixed(self, names: Iterable[str], fixed: bool = True) -> "ParamSpec":
        """Copy with the named parameters fixed (``fixed=True``) or freed."""
        names = set(names)
        self._check_known(names)
        return ParamSpec(tuple(replace(p, free=not fixed) if p.name in names else p for p in self.params))

    def with_defaults(self, values: Mapping[str, float]) -> "ParamSpec":
        """Copy with new defaults (validated against bounds)."""
        self._check_known(values)
        return ParamSpec(tuple(replace(p, default=float(values[p.name])) if p.name in values else p
                               for p in self.params))

    # -- views ----------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    @property
    def free_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params if p.free)

    @property
    def n_all(self) -> int:
        return len(self.params)

    @property
    def n_free(self) -> int:
        return sum(p.free for p in self.params)

    def index(self, name: str) -> int:
        """Index of ``name`` in the full vector."""
        try:
            return self._index[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def __contains__(self, name) -> bool:
        return name in self._index

    def indices(self, names: Iterable[str]) -> np.ndarray:
        """(len(names),) int32 indices of ``names`` in the full vector, in the order given:
        ``p[..., spec.indices(names)]`` is the vector of those parameters in that order,
        whatever the order of this spec."""
        return np.asarray([self.index(n) for n in names], np.int32).reshape(-1)

    def view(self, p) -> "ParamView":
        """Named read access to a full vector ``p`` (..., n_all): ``spec.view(p)["rg.tau_m"]``
        is ``p[..., index("rg.tau_m")]`` (..., ). Indices are static Python ints, so a view
        is jit/vmap safe; see :class:`ParamView`."""
        return ParamView(self, p)

    def sub(self, prefix: str) -> tuple["ParamSpec", np.ndarray]:
        """The entries named ``{prefix}.*`` with the prefix stripped, and their indices
        (int32) in this spec's full vector: ``p[idx]`` is the sub-controller's vector."""
        pre = prefix + "."
        idx = [i for i, q in enumerate(self.params) if q.name.startswith(pre)]
        if not idx:
            raise ParamError(f"no parameters named {pre}*")
        sub = ParamSpec(tuple(replace(self.params[i], name=self.params[i].name[len(pre):]) for i in idx))
        return sub, np.asarray(idx, np.int32)

    def prefixed(self, prefix: str) -> "ParamSpec":
        """Copy with every name prefixed ``{prefix}.``."""
        return ParamSpec(tuple(replace(q, name=f"{prefix}.{q.name}") for q in self.params))

    @property
    def free_idx(self) -> np.ndarray:
        return np.array([i for i, p in enumerate(self.params) if p.free], dtype=np.int32)

    def defaults(self, free_only: bool = False) -> np.ndarray:
        v = np.array([p.default for p in self.params], dtype=np.float32)
        return v[self.free_idx] if free_only else v

    def lower(self, free_only: bool = True) -> np.ndarray:
        v = np.array([p.lower for p in self.params], dtype=np.float32)
        return v[self.free_idx] if free_only else v

    def upper(self, free_only: bool = True) -> np.ndarray:
        v = np.array([p.upper for p in self.params], dtype=np.float32)
        return v[self.free_idx] if free_only else v

    # -- flat vectors -----------------------------------------------------------------
    def expand(self, theta):
        """Free vector ``(..., n_free)`` -> full vector ``(..., n_all)`` (jit/vmap safe)."""
        theta = jnp.asarray(theta)
        if theta.shape[-1] != self.n_free:
            raise ParamError(f"theta has {theta.shape[-1]} entries, spec has {self.n_free} free parameters")
        base = jnp.broadcast_to(jnp.asarray(self.defaults()), theta.shape[:-1] + (self.n_all,))
        return base.at[..., self.free_idx].set(theta)

    def clip(self, theta):
        """Clip a free vector into its bounds."""
        return jnp.clip(theta, self.lower(), self.upper())

    # -- named dicts / JSON --------------------------------------------------------------
    def to_dict(self, theta) -> dict[str, float]:
        """Free vector -> {name: value} for *all* parameters (fixed ones at their default)."""
        full = np.asarray(self.expand(np.asarray(theta, dtype=np.float32)))
        return {n: float(v) for n, v in zip(self.names, full)}

    def from_dict(self, values: Mapping[str, float], *, allow_missing: bool = True,
                  check_bounds: bool = True) -> np.ndarray:
        """{name: value} -> free vector. Unknown names, non-finite or out-of-bound values raise
        :class:`ParamError`; missing names take their defaults unless ``allow_missing=False``."""
        self._check_known(values)
        if not allow_missing:
            missing = [n for n in self.names if n not in values]
            if missing:
                raise ParamError(f"missing parameters: {missing[:10]}{' ...' if len(missing) > 10 else ''}")
        full = self.defaults().astype(np.float64)
        bad = []
        for n, v in values.items():
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ParamError(f"parameter {n!r}: value {v!r} is not a number") from None
            if not math.isfinite(v):
                raise ParamError(f"parameter {n!r}: value {v} is not finite")
            p = self.params[self._index[n]]
            tol = 1e-6 * max(1.0, abs(p.lower), abs(p.upper))   # float32 round-off at a bound
            if check_bounds and not (p.lower - tol <= v <= p.upper + tol):
                bad.append(f"{n}={v} not in [{p.lower}, {p.upper}]")
            v = min(max(v, p.lower), p.upper) if check_bounds else v
            full[self._index[n]] = v
        if bad:
            raise ParamError("parameters out of bounds: " + "; ".join(bad[:10]))
        return full[self.free_idx].astype(np.float32)

    def save(self, path: str | Path, theta, **meta) -> Path:
        """Write named parameters as JSON: ``{"params": {name: value}, "meta": {...}}``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"params": self.to_dict(theta), "meta": meta}
        path.write_text(json.dumps(doc, indent=1, sort_keys=False))
        return path

    def load(self, path: str | Path, **kw) -> np.ndarray:
        """Read a JSON written by :meth:`save` (or a bare {name: value} mapping) -> free vector."""
        path = Path(path)
        if not path.is_file():
            raise ParamError(f"parameter file not found: {path}")
        try:
            doc = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ParamError(f"parameter file {path} is not valid JSON: {e}") from None
        values = doc.get("params", doc) if isinstance(doc, dict) else None
        if not isinstance(values, dict):
            raise ParamError(f"parameter file {path}: expected an object of name: value")
        try:
            return self.from_dict(values, **kw)
        except ParamError as e:
            raise ParamError(f"parameter file {path}: {e}") from None

    def _check_known(self, names):
        unknown = [n for n in names if n not in self._index]
        if unknown:
            raise ParamError(f"unknown parameter names: {unknown[:10]}{' ...' if len(unknown) > 10 else ''}")

    def __hash__(self):
        return hash(self.params)

    def __eq__(self, other):
        return isinstance(other, ParamSpec) and self.params == other.params


class ParamView(Mapping):
    """Read-only {name: value} view of one full parameter vector ``p`` (..., n_all) of a
    :class:`ParamSpec`. The only way controllers read their parameters: by name, never by
    position, so reordering a spec (and its vector alike) changes nothing.

    ``v[name]`` -> (...,) array; ``name in v``; ``v.get(name, default)`` (default as a float32
    array); ``v.vector(names)`` -> (..., len(names)) in the given order; ``v.sub(prefix)`` ->
    the view of the entries ``{prefix}.*`` with the prefix stripped. Static indices (Python
    ints from the spec), so every read is a constant gather under jit/vmap.
    """

    __slots__ = ("spec", "p")

    def __init__(self, spec: ParamSpec, p):
        p = jnp.asarray(p)
        if p.shape[-1:] != (spec.n_all,):
            raise ParamError(f"parameter vector has shape {p.shape}, spec has {spec.n_all} entries")
        self.spec, self.p = spec, p

    def __getitem__(self, name: str):
        return self.p[..., self.spec.index(name)]

    def __contains__(self, name) -> bool:
        return name in self.spec

    def __iter__(self) -> Iterator[str]:
        return iter(self.spec.names)

    def __len__(self) -> int:
        return self.spec.n_all

    def get(self, name: str, default=None):
        if name in self.spec:
            return self[name]
        return None if default is None else jnp.asarray(default, jnp.float32)

    def vector(self, names: Iterable[str]):
        """(..., len(names)) values of ``names`` in that order."""
        return self.p[..., self.spec.indices(names)]

    def sub(self, prefix: str) -> "ParamView":
        """View of the entries ``{prefix}.*`` (names without the prefix)."""
        sub, idx = self.spec.sub(prefix)
        return ParamView(sub, self.p[..., idx])
