"""Read-only values of a resolved config (standard library only): :class:`FrozenTable`
for open tables, tuples for lists (:func:`freeze`), and back to plain TOML/JSON values
(:func:`thaw`)."""
from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any


class FrozenTable(Mapping):
    """A read-only mapping (an open table: ``controller.options``, ``mlr.schedules``,
    ``objective.weights``); nested lists are tuples, nested tables FrozenTables. Equal to a
    dict with the same items; hashable when its values are."""

    __slots__ = ("_d",)

    def __init__(self, items: Mapping[str, Any] = ()):
        object.__setattr__(self, "_d", {k: freeze(v) for k, v in dict(items).items()})

    def __getitem__(self, key: str) -> Any:
        return self._d[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._d.items())))

    def __setattr__(self, name, value):
        raise AttributeError("FrozenTable is read-only")

    def __reduce__(self):
        return FrozenTable, (self._d,)

    def __repr__(self) -> str:
        return f"FrozenTable({self._d!r})"


def freeze(v: Any) -> Any:
    """Mappings -> :class:`FrozenTable`, lists -> tuples (recursively)."""
    if isinstance(v, Mapping):
        return v if isinstance(v, FrozenTable) else FrozenTable(v)
    if isinstance(v, (list, tuple)):
        return tuple(freeze(x) for x in v)
    return v


def thaw(v: Any) -> Any:
    """The inverse of :func:`freeze`: plain dicts and lists."""
    if isinstance(v, Mapping):
        return {k: thaw(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [thaw(x) for x in v]
    return v
