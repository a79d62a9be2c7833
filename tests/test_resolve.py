"""mjxgait.core.resolve: registry entries by location, and what the three registries do with them."""
import pytest

from mjxgait.core.resolve import resolve


def test_resolve_names_objects_and_passes_others_through():
    import os.path
    assert resolve("os.path:join") is os.path.join
    assert resolve("collections:OrderedDict.fromkeys").__name__ == "fromkeys"
    f = lambda: 1                                                                 # noqa: E731
    assert resolve(f) is f


@pytest.mark.parametrize("bad", ["os.path", ":join", "os.path:", "no_such_module_x:f", "os.path:no_such_attr"])
def test_resolve_bad_location_names_it(bad):
    with pytest.raises(ValueError, match="registry entry"):
        resolve(bad)


def test_registries_take_locations(monkeypatch):
    from mjxgait.body import muscle as msl
    from mjxgait.spinal import openloop, registry
    monkeypatch.setitem(registry.REGISTRY, "ol2", registry.Architecture("mjxgait.spinal.openloop:from_config", "x"))
    c = registry.make("ol2", dt=0.01)
    assert isinstance(c, openloop.OpenLoopController) and c.dt == 0.01
    monkeypatch.setitem(msl.MUSCLE_MODELS, "c2", "mjxgait.body.muscle:Compliant")
    assert isinstance(msl.make_muscle_model("c2", newton=3), msl.Compliant)
