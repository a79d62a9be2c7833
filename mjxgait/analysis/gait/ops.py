"""Fixed-shape helpers on time series and masks shared by the gait modules (jit/vmap-safe,
no Python control flow on data): edges, runs, the first k events, the two masked means and
the distance walked before a fall."""
from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike


def rise(c: jax.Array) -> jax.Array:
    """c (T, ...) bool -> (T, ...) True where c turns True along time (never at sample 0)."""
    return jnp.concatenate([jnp.zeros_like(c[:1]), c[1:] & ~c[:-1]], axis=0)


def fall(c: jax.Array) -> jax.Array:
    """c (T, ...) bool -> (T, ...) True at the first sample after c was True (never at sample 0)."""
    return jnp.concatenate([jnp.zeros_like(c[:1]), ~c[1:] & c[:-1]], axis=0)


def first_k(e: jax.Array, k: int) -> jax.Array:
    """Indices of the first ``k`` True entries of e (T,) bool -> (k,) int32, filled with T."""
    n = e.shape[0]
    pos = jnp.cumsum(e) - 1
    return jnp.full((k,), n, jnp.int32).at[jnp.where(e, pos, k)].set(
        jnp.arange(n, dtype=jnp.int32), mode="drop")


def run_lengths(c: jax.Array) -> tuple[jax.Array, jax.Array]:
    """c (T,) bool -> (length of the run each sample belongs to (T,) int32, interior (T,)
    bool: the run touches neither end of the record)."""
    T = c.shape[0]
    change = jnp.concatenate([jnp.ones((1,), bool), c[1:] != c[:-1]])
    rid = jnp.cumsum(change) - 1
    length = jax.ops.segment_sum(jnp.ones((T,), jnp.int32), rid, num_segments=T)[rid]
    return length, (rid != 0) & (rid != rid[-1])


def fill_short(c: jax.Array, n_min: int, value: bool) -> jax.Array:
    """Flip interior runs of ``c == value`` shorter than ``n_min`` samples. c (T,) bool."""
    if n_min <= 1:
        return c
    length, interior = run_lengths(c)
    return jnp.where((c == value) & (length < n_min) & interior, ~c, c)


def mean_where(x: jax.Array, m: jax.Array, axis: int | tuple[int, ...] = -1) -> jax.Array:
    """Mean of x where the bool mask m holds, along ``axis``; NaN where m has no True."""
    n = jnp.sum(m, axis)
    return jnp.where(n > 0, jnp.sum(jnp.where(m, x, 0.0), axis) / jnp.maximum(n, 1), jnp.nan)


def masked_mean(x: jax.Array, m: jax.Array) -> jax.Array:
    """Weighted mean over the last axis, for costs: x, m (..., T) (m a float weight, e.g.
    ``sample_mask``) -> (...,); 0 where nothing is masked in; non-finite x count as 0
    (:func:`mean_where` is the NaN-where-empty mean of the reported measures)."""
    x = jnp.where(jnp.isfinite(x), x, 0.0)
    return jnp.sum(x * m, -1) / jnp.maximum(jnp.sum(m, -1), 1.0)


def distance_before_fall(pelvis_x: jax.Array, alive: ArrayLike) -> tuple[jax.Array, jax.Array]:
    """pelvis_x, alive (B, T) -> (distance [m] from sample 0 to the last alive sample
    (0 if never alive), index of the last alive sample (-1 if none))."""
    alive = jnp.asarray(alive, bool)
    T = alive.shape[-1]
    any_alive = jnp.any(alive, -1)
    last = T - 1 - jnp.argmax(alive[:, ::-1], -1)
    x_last = jnp.take_along_axis(pelvis_x, last[:, None], -1)[:, 0]
    d = jnp.where(any_alive, x_last - pelvis_x[:, 0], 0.0)
    return jnp.where(jnp.isfinite(d), d, 0.0), jnp.where(any_alive, last, -1)
