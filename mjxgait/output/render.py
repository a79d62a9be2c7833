"""Headless video of a recorded gait (MuJoCo's renderer; EGL on GPU machines and on Mesa).

``MUJOCO_GL`` defaults to ``egl`` here; rendering failures are returned as an error
string by :func:`render_video` so a sweep never dies for want of OpenGL.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")


def render_frames(mj_model, qpos: np.ndarray, *, every: int = 1, width: int = 480,
                  height: int = 360, track_body: str = "pelvis"):
    """Render ``qpos`` rows (T, nq) to RGB frames (N, height, width, 3) uint8 with a
    side-view camera tracking ``track_body``."""
    import mujoco

    data = mujoco.MjData(mj_model)
    renderer = mujoco.Renderer(mj_model, height, width)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    bid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, track_body)
    cam.trackbodyid = max(bid, 0)
    cam.distance, cam.azimuth, cam.elevation = 3.0, 90.0, -10.0
    frames = []
    try:
        for q in np.asarray(qpos)[::every]:
            data.qpos[:] = q
            mujoco.mj_forward(mj_model, data)
            renderer.update_scene(data, camera=cam)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    return np.stack(frames)


def render_video(mj_model, qpos: np.ndarray, record_dt: float, path: str | Path,
                 fps: int = 30) -> str | None:
    """Write an mp4 of the trajectory at about ``fps``. Returns None on success, else the
    reason it could not be rendered."""
    try:
        import imageio.v2 as imageio

        every = max(1, int(round(1.0 / (fps * record_dt))))
        frames = render_frames(mj_model, qpos, every=every)
        imageio.mimwrite(str(path), list(frames), fps=1.0 / (every * record_dt),
                         macro_block_size=8)
        return None
    except Exception as e:  # OpenGL or codec missing: report, do not crash the run
        return f"{type(e).__name__}: {e}"
