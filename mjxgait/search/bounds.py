"""Box bounds of the search space: the smooth sigmoid transform (used by CMA-ES with
``bounds = "sigmoid"`` and by gradient refinement) and the reflection of CMA-ES (``"reflect"``)."""
from __future__ import annotations

import jax
import jax.numpy as jnp


def to_bounded(z, lower, upper):
    """Unbounded ``z (..., n)`` -> ``theta = lower + (upper - lower) * sigmoid(z)``, clipped
    into ``[lower, upper]`` against float32 rounding. ``lower == upper`` gives ``lower``."""
    lower, upper = jnp.asarray(lower, jnp.float32), jnp.asarray(upper, jnp.float32)
    theta = lower + (upper - lower) * jax.nn.sigmoid(jnp.asarray(z, jnp.float32))
    return jnp.clip(theta, lower, upper)


def to_unbounded(theta, lower, upper, eps: float = 1e-6):
    """Inverse of :func:`to_bounded`: ``logit((theta - lower) / (upper - lower))``, the
    normalised position clipped to ``[eps, 1 - eps]`` (a bound maps to ~±13.8 for 1e-6)."""
    lower, upper = jnp.asarray(lower, jnp.float32), jnp.asarray(upper, jnp.float32)
    width = upper - lower
    u = jnp.where(width > 0, (jnp.asarray(theta, jnp.float32) - lower) / jnp.where(width > 0, width, 1.0), 0.5)
    u = jnp.clip(u, eps, 1.0 - eps)
    return jnp.log(u) - jnp.log1p(-u)


def reflect_unit(z):
    """Triangle wave of period 2 mapping R onto [0, 1] (identity on [0, 1], mirrored
    beyond): the reflection boundary handling of CMA-ES."""
    u = jnp.mod(jnp.asarray(z, jnp.float32), 2.0)
    return jnp.where(u > 1.0, 2.0 - u, u)


def _box_maps(bounds: str, lower, upper):
    """(z -> theta, theta -> z) for the CMA search space."""
    if bounds == "sigmoid":
        return (lambda z: to_bounded(z, lower, upper)), (lambda th: to_unbounded(th, lower, upper))
    lower, upper = jnp.asarray(lower, jnp.float32), jnp.asarray(upper, jnp.float32)
    width = upper - lower
    safe = jnp.where(width > 0, width, 1.0)

    def fwd(z):
        return jnp.clip(lower + width * reflect_unit(z), lower, upper)

    def inv(th):
        return jnp.where(width > 0, (jnp.asarray(th, jnp.float32) - lower) / safe, 0.5)

    return fwd, inv
