"""Batch helpers shared by every layer: chunked evaluation over a leading batch axis and the
check that a batch splits evenly over devices.

``map_chunked`` is the one way the package bounds memory on a large batch (rollouts in
:mod:`mjxgait.body.sim` and :mod:`mjxgait.scenario.experiment`, scores in
:mod:`mjxgait.analysis.score`, CMA-ES fitness in :mod:`mjxgait.search.cmaes`);
``check_divisible`` the one population/device check (CMA-ES config, the sweep CLI, the
benchmark kernels).
"""
from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp


def map_chunked(fn: Callable, xs: Any, chunk: int | None, *, batched: bool = False) -> Any:
    """Apply ``fn`` to every entry of ``xs`` along axis 0, ``chunk`` entries at a time.

    ``xs``: an array or a pytree of arrays sharing the leading axis ``n`` (``None`` leaves
    allowed, passed through). Returns a pytree whose leaves have leading axis ``n``, in the
    order of ``xs``. ``chunk``: ``None``/``0`` or ``>= n`` -> one call on the whole batch;
    otherwise blocks of ``chunk`` run one after another under ``lax.map`` (peak memory of
    one block).

    - ``batched=False``: ``fn`` maps one entry (no batch axis) and is vmapped; a chunked
      call is ``lax.map(fn, xs, batch_size=chunk)`` (``n // chunk`` full blocks scanned, the
      remainder one further vmap).
    - ``batched=True``: ``fn`` takes and returns a block with a leading axis; a chunked call
      pads ``xs`` to a multiple of ``chunk`` by repeating its last entry (real inputs, so
      the padding cannot produce NaN), maps over ``(n_blocks, chunk, ...)`` blocks and drops
      the padding, so every block has the same shape (one compiled body).
    """
    n = jax.tree.leaves(xs)[0].shape[0]
    if not chunk or chunk >= n:
        return fn(xs) if batched else jax.vmap(fn)(xs)
    if not batched:
        return jax.lax.map(fn, xs, batch_size=int(chunk))
    n_blocks = -(-n // chunk)
    pad = n_blocks * chunk - n

    def split(x):
        if pad:
            x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)])
        return x.reshape((n_blocks, chunk) + x.shape[1:])

    out = jax.lax.map(fn, jax.tree.map(split, xs))
    return jax.tree.map(lambda y: y.reshape((n_blocks * chunk,) + y.shape[2:])[:n], out)


def check_divisible(n: int, n_devices: int, what: str = "population") -> None:
    """Raise ValueError unless a batch of ``n`` splits into equal blocks over ``n_devices``
    devices (``what`` names the batch in the message)."""
    if n_devices > 1 and n % n_devices:
        raise ValueError(f"{what} {n} is not divisible by the {n_devices} devices it is "
                         f"sharded over; choose a multiple of {n_devices} (or fewer devices)")
