"""Where the video's time goes: rendering (MuJoCo's offscreen renderer) vs encoding (ffmpeg,
libx264), for one trajectory at one or more video settings, all in one process (docs/performance.md).

For each setting (WIDTHxHEIGHT@FPS:QUALITY, QUALITY a key of
:data:`mjxgait.output.render.VIDEO_QUALITY`) it times, on the same frames:
  render_s: :func:`mjxgait.output.render.iter_frames` alone (frames dropped);
  encode_s: :class:`mjxgait.output.render.Mp4Writer` fed the frames already rendered (held in
            memory: keep the clip short), from the first write to ffmpeg's exit;
  total_s:  :func:`mjxgait.output.render.render_video`, the streaming path ``simulate`` uses.
The trajectory is a ``trajectory.npz`` (its ``qpos``, 100 Hz) or, without one, a synthetic
walk of ``--seconds`` on the config's model (pelvis forward at 1.2 m/s, legs swinging at 1 Hz).
Prints one JSON object.

    python scripts/research/bench_video.py [--npz RUN/trajectory.npz] [--seconds 2]
        [--model models/gait2d_walk.xml] [--settings 480x360@30:full,480x360@30:fast]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def synthetic_qpos(seconds: float, dt: float = 0.01) -> np.ndarray:
    """(T, 9) gait2d qpos [m, rad]: pelvis_tx at 1.2 m/s, hips / knees / ankles at 1 Hz, the
    left leg half a cycle behind."""
    t = np.arange(int(round(seconds / dt))) * dt
    q = np.zeros((len(t), 9))
    q[:, 0] = 1.2 * t
    for leg, shift in ((0, 0.0), (1, np.pi)):
        ph = 2 * np.pi * t + shift
        q[:, 3 + 3 * leg] = 0.4 * np.sin(ph)
        q[:, 4 + 3 * leg] = -0.5 * (1 + np.sin(ph - 1.0))
        q[:, 5 + 3 * leg] = 0.2 * np.sin(ph + 0.5)
    return q


def parse_setting(s: str) -> tuple[int, int, int, str]:
    """'480x360@30:full' -> (480, 360, 30, 'full'); no ':QUALITY' -> 'fast'."""
    s, _, quality = s.partition(":")
    size, fps = s.split("@")
    w, h = size.split("x")
    return int(w), int(h), int(fps), quality or "fast"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--npz", help="trajectory.npz of a run (its qpos); default a synthetic walk")
    ap.add_argument("--seconds", type=float, default=2.0, help="synthetic walk length [s]")
    ap.add_argument("--model", default=str(REPO / "models" / "gait2d_walk.xml"))
    ap.add_argument("--settings", default="480x360@30:full,480x360@30:fast",
                    help="comma-separated WIDTHxHEIGHT@FPS:QUALITY (default: the old and the new default)")
    ap.add_argument("--out", default="/tmp/bench_video", help="folder for the mp4 files")
    a = ap.parse_args()

    from mjxgait.output import render
    render.headless_gl()
    import mujoco

    model = mujoco.MjModel.from_xml_path(a.model)
    qpos = np.load(a.npz)["qpos"] if a.npz else synthetic_qpos(a.seconds)
    dt = 0.01
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    list(render.iter_frames(model, qpos, [0], width=64, height=48))   # OpenGL start-up, untimed
    rows = []
    for s in a.settings.split(","):
        w, h, fps, quality = parse_setting(s)
        idx = render.frame_indices(len(qpos), dt, fps)
        t0 = time.perf_counter()
        frames = list(render.iter_frames(model, qpos, idx, width=w, height=h, quality=quality))
        render_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        with render.Mp4Writer(out / f"enc_{w}x{h}_{fps}_{quality}.mp4", w, h, fps) as wr:
            for f in frames:
                wr.write(f)
        encode_s = time.perf_counter() - t0
        del frames
        path = out / f"video_{w}x{h}_{fps}_{quality}.mp4"
        t0 = time.perf_counter()
        err = render.render_video(model, qpos, dt, path, fps, width=w, height=h, quality=quality)
        total_s = time.perf_counter() - t0
        rows.append(dict(setting=s, frames=len(idx), pixels_per_frame=w * h, render_s=round(render_s, 3),
                         encode_s=round(encode_s, 3), total_s=round(total_s, 3),
                         render_ms_per_frame=round(1e3 * render_s / len(idx), 2),
                         encode_ms_per_frame=round(1e3 * encode_s / len(idx), 2),
                         bytes=path.stat().st_size if not err else None, error=err))
    print(json.dumps(dict(machine=platform.processor() or platform.machine(), cpus=os.cpu_count(),
                          mujoco_gl=os.environ.get("MUJOCO_GL"), video_seconds=len(qpos) * dt,
                          source=a.npz or f"synthetic {a.seconds:g} s", rows=rows), indent=1))


if __name__ == "__main__":
    main()
