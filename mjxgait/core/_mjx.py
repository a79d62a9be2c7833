"""``mujoco.mjx`` imported once, quietly: MJX prints "Failed to import warp: ..." to stdout
when warp-lang is absent; we use ``impl="jax"`` only, and the CLIs' stdout must stay clean
(bench prints JSON lines). Modules write ``from mjxgait.core._mjx import mjx``."""
import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401


def local_device():
    """The device MJX puts models and data on: this process's first device. MJX's own
    default is ``jax.devices()[0]``, which in a run of several processes
    (:mod:`mjxgait.search.distributed`) is process 0's, out of reach of the others."""
    import jax
    return jax.local_devices()[0]
