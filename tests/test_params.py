"""ParamSpec named views (sub-specs by prefix)."""
import numpy as np
import pytest


def test_sub_and_prefixed_read_by_name():
    from mjxgait.core.params import Param, ParamError, ParamSpec
    spec = ParamSpec((Param("a.x", 1.0, 0, 2), Param("b.y", 2.0, 0, 3), Param("a.z", 3.0, 0, 4)))
    sub, idx = spec.sub("a")
    assert sub.names == ("x", "z") and list(idx) == [0, 2]
    assert sub.prefixed("a").names == ("a.x", "a.z")
    np.testing.assert_array_equal(spec.defaults()[idx], sub.defaults())
    with pytest.raises(ParamError):
        spec.sub("c")


def test_view_reads_by_name_and_sub_specs():
    import jax
    import jax.numpy as jnp
    from mjxgait.core.params import Param, ParamError, ParamSpec
    spec = ParamSpec((Param("a.x", 1.0, 0, 5), Param("b", 2.0, 0, 5), Param("a.y", 3.0, 0, 5)))
    p = jnp.asarray([[1.0, 2.0, 3.0], [4.0, 5.0, 0.5]])              # (2, n_all)
    v = spec.view(p)
    np.testing.assert_array_equal(v["a.y"], [3.0, 0.5])
    np.testing.assert_array_equal(v.vector(["a.y", "a.x"]), [[3.0, 1.0], [0.5, 4.0]])
    s = v.sub("a")
    assert list(s) == ["x", "y"] and "y" in s and "b" not in s and len(s) == 2
    np.testing.assert_array_equal(s["x"], [1.0, 4.0])
    assert v.get("zzz") is None and float(v.get("zzz", 7.0)) == 7.0
    np.testing.assert_array_equal(spec.indices(["a.y", "b"]), [2, 1])
    assert "b" in spec and "c" not in spec
    with pytest.raises(ParamError):
        spec.view(jnp.zeros(2))
    with pytest.raises(ParamError):
        v["nope"]
    f = jax.jit(lambda q: spec.view(q)["b"] * 2)                        # static indices
    assert float(f(jnp.asarray([1.0, 2.5, 3.0]))) == 5.0
