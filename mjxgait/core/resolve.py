"""Lazy registry entries: ``"package.module:attr"`` strings resolved on first use.

The three registries (controllers, :data:`mjxgait.spinal.registry.REGISTRY`; muscle models,
:data:`mjxgait.body.muscle.MUSCLE_MODELS`; objective terms,
:data:`mjxgait.analysis.objectives.TERMS`) take either the object itself or its dotted
location, so that adding one is one new module plus one registration line, with no import
line to add, and the registry's module does not import every entry's module.
"""
from __future__ import annotations

import importlib
from typing import Any


def resolve(ref: Any) -> Any:
    """``ref`` itself, or the object a ``"package.module:attr"`` string names (attr may be
    dotted, ``"m:Class.method"``). A malformed string or a missing module/attribute raises
    ValueError naming ``ref``."""
    if not isinstance(ref, str):
        return ref
    mod, sep, attr = ref.partition(":")
    if not sep or not mod or not attr:
        raise ValueError(f"registry entry {ref!r}: expected 'package.module:attr'")
    try:
        obj = importlib.import_module(mod)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"registry entry {ref!r}: {e}") from None
    return obj
