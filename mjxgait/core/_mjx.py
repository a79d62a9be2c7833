"""``mujoco.mjx`` imported once, quietly: MJX prints "Failed to import warp: ..." to stdout
when warp-lang is absent; we use ``impl="jax"`` only, and the CLIs' stdout must stay clean
(bench prints JSON lines). Modules write ``from mjxgait.core._mjx import mjx``."""
import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
