"""Headless video of a recorded gait (MuJoCo's renderer; EGL on GPU machines and on Mesa).

The OpenGL backend: ``MUJOCO_GL`` as the user set it; the command-line mains set ``egl``
before mujoco is imported (:func:`mjxgait.cli.common.setup_jax_env`); a render called from
the Python API without it gets ``egl`` too, on Linux, when it renders its first frame
(:func:`headless_gl`; importing this module changes nothing). Rendering failures are
returned as an error string by :func:`render_video` so a sweep never dies for want of OpenGL.

Frames go straight into an ffmpeg encoder (the binary that ``imageio-ffmpeg`` ships) through
a pipe, one at a time, so memory does not grow with the run's length. The encoder is started
without a Python ``preexec_fn``: the interpreter then never runs its fork hooks (JAX's hook
warns that ``os.fork()`` in a multithreaded process may deadlock) and the child is created by
``vfork``/``posix_spawn`` and ``exec``'d at once. ``start_new_session`` keeps Ctrl-C away
from the encoder; an interrupted or failed encode removes its partial file.

Where the time goes (docs/performance.md, ``scripts/research/bench_video.py``): on a CPU
(Mesa's software OpenGL) rendering, not encoding, takes nearly all of it, and most of a
frame's render is the 4096 x 4096 shadow map and the 4x multisampling, whatever the frame
size. The default quality ``"fast"`` (:data:`VIDEO_QUALITY`) therefore draws no shadows, no
floor reflection and no multisampling; ``"full"`` is the model's own look (the old video).
"""
from __future__ import annotations

import copy
import importlib
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def headless_gl() -> None:
    """Give MuJoCo's renderer a headless OpenGL backend if none was chosen: on Linux, with
    ``MUJOCO_GL`` unset, set it to ``egl``. mujoco reads the variable when it is imported, so
    if it was imported already (it was, for the model) its backend module is read again."""
    if os.environ.get("MUJOCO_GL") or platform.system() != "Linux":
        return
    os.environ["MUJOCO_GL"] = "egl"
    if "mujoco" in sys.modules:
        from mujoco.rendering.classic import gl_context
        importlib.reload(gl_context)


#: Render settings per ``output.video_quality``: shadows and floor reflection on or off, and the
#: multisampling (``offsamples``; None: the model's own, 4 by default). ``"full"`` is the model's
#: own look, ``"fast"`` (the default) the same scene without the costly effects.
VIDEO_QUALITY = {"fast": dict(shadows=False, reflection=False, samples=0),
                 "full": dict(shadows=True, reflection=True, samples=None)}


def frame_indices(n_samples: int, record_dt: float, fps: int) -> np.ndarray:
    """Indices of the recorded samples shown at the video times k / ``fps`` (nearest sample).

    The video lasts what the recording lasts (``n_samples * record_dt``, rounded to whole
    frames) and plays at exactly ``fps``; above the recording rate samples repeat."""
    n_frames = max(1, int(round(n_samples * record_dt * fps)))
    k = np.arange(n_frames)
    return np.minimum(np.rint(k / (fps * record_dt)).astype(int), n_samples - 1)


class Mp4Writer:
    """H.264 mp4 writer fed RGB frames (height, width, 3) uint8 at a fixed integer ``fps``.

    Use as a context manager; :meth:`close` waits for ffmpeg and raises ``RuntimeError`` with
    its message if it failed. An exception inside the ``with`` block kills the encoder and
    removes the partial file."""

    def __init__(self, path, width: int, height: int, fps: int, crf: int = 25):
        import imageio_ffmpeg

        if width % 2 or height % 2:
            raise ValueError(f"H.264 needs even frame sizes, got {width}x{height}")
        self.path, self.size, self.n = Path(path), (int(height), int(width)), 0
        self._err = tempfile.TemporaryFile()
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error",
               "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", str(int(fps)),
               "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", str(crf),
               "-r", str(int(fps)), str(self.path)]
        self._p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                   stderr=self._err, start_new_session=True)

    def write(self, frame: np.ndarray) -> None:
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if frame.shape != (*self.size, 3):
            raise ValueError(f"frame shape {frame.shape} != {(*self.size, 3)}")
        try:
            self._p.stdin.write(frame.tobytes())
        except BrokenPipeError:
            self.close()                      # raises with ffmpeg's message
            raise
        self.n += 1

    def close(self) -> None:
        if self._p.stdin and not self._p.stdin.closed:
            try:
                self._p.stdin.close()
            except BrokenPipeError:
                pass
        rc = self._p.wait()
        self._err.seek(0)
        msg = self._err.read().decode(errors="replace").strip()
        self._err.close()
        if rc != 0:
            raise RuntimeError(f"ffmpeg exited with status {rc}: {msg[-500:]}")

    def abort(self) -> None:
        self._p.kill()
        self._p.wait()
        self._err.close()
        self.path.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


def iter_frames(mj_model, qpos: np.ndarray, indices=None, *, width: int = 480,
                height: int = 360, track_body: str = "pelvis", quality: str = "fast"):
    """Yield RGB frames (height, width, 3) uint8 of the ``qpos`` rows (T, nq) at ``indices``
    (default: every row) from a side-view camera tracking ``track_body``; a repeated index
    yields the previous frame again without rendering it. ``quality``: a key of
    :data:`VIDEO_QUALITY` (``mj_model`` itself is never changed)."""
    headless_gl()
    import mujoco

    if quality not in VIDEO_QUALITY:
        raise ValueError(f"video quality {quality!r}: choose one of {sorted(VIDEO_QUALITY)}")
    q = VIDEO_QUALITY[quality]
    if q["samples"] is not None:
        mj_model = copy.copy(mj_model)                 # a copy: the caller's model keeps its look
        mj_model.vis.quality.offsamples = q["samples"]
    qpos = np.asarray(qpos)
    indices = np.arange(len(qpos)) if indices is None else np.asarray(indices)
    data = mujoco.MjData(mj_model)
    renderer = mujoco.Renderer(mj_model, height, width)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = q["shadows"]
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = q["reflection"]
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    bid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, track_body)
    cam.trackbodyid = max(bid, 0)
    cam.distance, cam.azimuth, cam.elevation = 3.0, 90.0, -10.0
    last, frame = None, None
    try:
        for i in indices:
            if i != last:
                data.qpos[:] = qpos[i]
                mujoco.mj_forward(mj_model, data)
                renderer.update_scene(data, camera=cam)
                frame, last = renderer.render().copy(), i
            yield frame
    finally:
        renderer.close()


def render_frames(mj_model, qpos: np.ndarray, *, every: int = 1, width: int = 480,
                  height: int = 360, track_body: str = "pelvis", quality: str = "fast"):
    """Render every ``every``-th ``qpos`` row (T, nq) to RGB frames (N, height, width, 3)
    uint8 with a side-view camera tracking ``track_body`` (``quality``: :data:`VIDEO_QUALITY`)."""
    idx = np.arange(0, len(qpos), every)
    return np.stack(list(iter_frames(mj_model, qpos, idx, width=width, height=height,
                                     track_body=track_body, quality=quality)))


def render_video(mj_model, qpos: np.ndarray, record_dt: float, path: str | Path,
                 fps: int = 30, *, width: int = 480, height: int = 360,
                 quality: str = "fast") -> str | None:
    """Write an mp4 of the trajectory (qpos (T, nq) sampled every ``record_dt`` [s]) playing
    in real time at exactly ``fps`` frames per second (:func:`frame_indices`), ``width`` x
    ``height`` pixels, rendered at ``quality`` (:data:`VIDEO_QUALITY`), each frame streamed
    into the encoder as it is rendered. Returns None on success, else the reason it could not
    be rendered (OpenGL or encoder missing); a failed video leaves no file behind."""
    try:
        idx = frame_indices(len(qpos), record_dt, int(fps))
        with Mp4Writer(path, width, height, int(fps)) as w:
            for frame in iter_frames(mj_model, qpos, idx, width=width, height=height,
                                     quality=quality):
                w.write(frame)
        return None
    except Exception as e:  # OpenGL or codec missing: report, do not crash the run
        Path(path).unlink(missing_ok=True)
        return f"{type(e).__name__}: {e}"
