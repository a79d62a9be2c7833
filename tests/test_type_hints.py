"""The numeric cores are fully annotated (issue 15 item 8): every function defined in these
modules annotates each parameter and its return, and the annotations resolve at runtime
(``typing.get_type_hints``; a name only imported under TYPE_CHECKING or misspelt fails)."""
import importlib
import inspect
import typing

import pytest

CORES = ("mjxgait.analysis.score", "mjxgait.spinal.neurons", "mjxgait.analysis.gait.thesis_cycle",
         "mjxgait.analysis.gait.costs", "mjxgait.analysis.gait.events", "mjxgait.analysis.gait.measures",
         "mjxgait.analysis.gait.summary", "mjxgait.analysis.gait.ops", "mjxgait.analysis.sensitivity",
         "mjxgait.analysis.smooth_measures", "mjxgait.analysis.objectives")


def functions_of(mod):
    for name, obj in vars(mod).items():
        fn = inspect.unwrap(getattr(obj, "__wrapped__", obj))         # jax.jit keeps __wrapped__
        if inspect.isfunction(fn) and fn.__module__ == mod.__name__ and fn.__name__ != "<lambda>":
            yield name, fn


@pytest.mark.parametrize("modname", CORES)
def test_numeric_cores_are_annotated(modname):
    mod = importlib.import_module(modname)
    fns = dict(functions_of(mod))
    assert fns, modname
    missing = []
    for name, fn in fns.items():
        hints = typing.get_type_hints(fn)
        params = [p for p in inspect.signature(fn).parameters.values()]
        missing += [f"{name}({p.name})" for p in params if p.name not in hints]
        if "return" not in hints:
            missing.append(f"{name} -> ?")
    assert not missing, f"{modname}: unannotated {missing}"
