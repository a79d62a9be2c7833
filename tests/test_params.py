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
