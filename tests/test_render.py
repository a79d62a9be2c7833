"""The video encoder: exactly the config's frame rate, real-time length, no fork of the
threaded JAX process (no ``os.fork() was called`` warning), no partial file on failure."""
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from mjxgait.output import render


def _probe(path) -> str:
    import imageio_ffmpeg
    r = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                       capture_output=True, text=True)
    return r.stderr


def test_frame_indices_play_in_real_time_at_the_given_rate():
    idx = render.frame_indices(2000, 0.01, 30)                 # 20 s at 100 Hz
    assert len(idx) == 600 and idx[0] == 0 and idx[-1] <= 1999  # 600 frames / 30 fps = 20 s
    np.testing.assert_array_equal(idx[:4], [0, 3, 7, 10])      # nearest sample to k / 30 s
    assert np.all(np.diff(idx) > 0)
    idx = render.frame_indices(10, 0.01, 240)                  # faster than the recording
    assert len(idx) == 24 and idx[-1] == 9 and np.all(np.diff(idx) >= 0)
    assert len(render.frame_indices(1, 0.01, 30)) == 1


def _fork_warnings(record):
    return [w for w in record if "fork" in str(w.message)]


def test_encoder_writes_the_rate_and_never_forks_the_jax_process(tmp_path):
    import jax
    jax.devices()                                   # JAX's at-fork warning hook is installed now
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        # the detector works: a Popen with a Python preexec_fn runs the fork hooks
        subprocess.run(["true"], preexec_fn=lambda: None)
    assert _fork_warnings(seen), "JAX's fork warning hook is not active: the test cannot see a fork"

    frames = np.zeros((45, 64, 96, 3), np.uint8)
    frames[:, :, :, 0] = np.arange(45, dtype=np.uint8)[:, None, None] * 5
    path = tmp_path / "v.mp4"
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with render.Mp4Writer(path, 96, 64, 30) as w:
            for f in frames:
                w.write(f)
    assert not _fork_warnings(seen), [str(w.message) for w in seen]
    info = _probe(path)
    assert " 30 fps" in info and "96x64" in info and "Duration: 00:00:01.50" in info, info


def test_failed_encode_leaves_no_file(tmp_path):
    path = tmp_path / "v.mp4"
    with pytest.raises(ValueError, match="frame shape"):
        with render.Mp4Writer(path, 32, 32, 30) as w:
            w.write(np.zeros((32, 32, 3), np.uint8))
            w.write(np.zeros((16, 32, 3), np.uint8))          # wrong size
    assert not path.exists()
    with pytest.raises(ValueError, match="even"):
        render.Mp4Writer(path, 31, 32, 30)


def test_video_needs_only_imageio_ffmpeg(tmp_path):
    """The encoder uses the ffmpeg binary of imageio-ffmpeg; imageio itself is no dependency."""
    import sys
    code = ("import sys; sys.modules['imageio'] = None\n"          # any import of imageio fails
            "import numpy as np\n"
            "from mjxgait.output.render import Mp4Writer\n"
            f"with Mp4Writer({str(tmp_path / 'v.mp4')!r}, 32, 32, 30) as w:\n"
            "    [w.write(np.zeros((32, 32, 3), np.uint8)) for _ in range(3)]\n")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    assert (tmp_path / "v.mp4").stat().st_size > 0


def test_import_leaves_the_environment_and_render_picks_a_headless_backend(tmp_path):
    """Importing the module sets nothing; rendering from the Python API, with mujoco imported
    first and MUJOCO_GL unset, still gets EGL (render.headless_gl) and writes the video."""
    import os
    import sys
    code = ("import os, mujoco, numpy as np\n"
            "from mjxgait.output import render\n"
            "assert 'MUJOCO_GL' not in os.environ\n"
            "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"0.1\"/>"
            "<body name=\"pelvis\"><freejoint/><geom size=\"0.1\"/></body></worldbody></mujoco>')\n"
            f"err = render.render_video(m, np.tile(m.qpos0, (6, 1)), 0.05, {str(tmp_path / 'v.mp4')!r}, fps=20)\n"
            "print(err, os.environ.get('MUJOCO_GL'))\n")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    probe = "import mujoco; from mujoco.egl import GLContext; GLContext(8, 8).make_current()"
    if subprocess.run([sys.executable, "-c", probe], capture_output=True, env={**env, "MUJOCO_GL": "egl"},
                      timeout=120).returncode != 0:
        pytest.skip("no EGL on this machine")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split()[-2:] == ["None", "egl"], r.stdout + r.stderr[-1000:]
    assert (tmp_path / "v.mp4").stat().st_size > 0


_SHADOW_SCENE = ('<mujoco><visual><quality shadowsize="1024"/></visual><worldbody>'
                 '<light pos="0 0 4" dir="0 0 -1" directional="true" castshadow="true"/>'
                 '<geom type="plane" size="5 5 0.1" rgba="0.8 0.8 0.8 1"/>'
                 '<body name="pelvis" pos="0 0 0.5"><freejoint/><geom size="0.25" rgba="1 0 0 1"/></body>'
                 '</worldbody></mujoco>')


def _egl_or_skip():
    import os
    import sys
    probe = "import mujoco; from mujoco.egl import GLContext; GLContext(8, 8).make_current()"
    if os.environ.get("MUJOCO_GL", "egl") != "egl" or subprocess.run(
            [sys.executable, "-c", probe], capture_output=True, env={**os.environ, "MUJOCO_GL": "egl"},
            timeout=120).returncode != 0:
        pytest.skip("no EGL on this machine")


def test_default_video_quality_drops_the_costly_effects_and_full_keeps_them(tmp_path):
    """The default ("fast") renders without shadows, floor reflection and multisampling, the
    costly part of a CPU frame; "full" is the model's own look (the old video). A floor shadow
    under a lit ball shows in full only, the caller's model is left as it was, and the default
    video is a valid file at the old size and rate. The frames are rendered in a fresh process
    with MUJOCO_GL=egl: in the suite's worker another test may have loaded mujoco's GLFW
    backend, which has no display here."""
    _egl_or_skip()
    assert render.VIDEO_QUALITY["fast"] == dict(shadows=False, reflection=False, samples=0)
    assert render.VIDEO_QUALITY["full"] == dict(shadows=True, reflection=True, samples=None)
    path = tmp_path / "v.mp4"
    script = f"""
import mujoco, numpy as np, pytest
from mjxgait.output import render
m = mujoco.MjModel.from_xml_string({_SHADOW_SCENE!r})
samples = m.vis.quality.offsamples
q = np.tile(m.qpos0, (1, 1))
fast, full = (next(render.iter_frames(m, q, width=96, height=64, quality=k)).astype(float)
              for k in ("fast", "full"))
assert m.vis.quality.offsamples == samples == 4, m.vis.quality.offsamples
floor = lambda f: f[-20:, :, :].mean(-1)                        # bottom rows: the floor
assert floor(full).min() < 0.7 * floor(fast).min(), (floor(full).min(), floor(fast).min())  # shadow in full only
with pytest.raises(ValueError, match="quality"):
    next(render.iter_frames(m, q, quality="best"))
assert render.render_video(m, np.tile(m.qpos0, (4, 1)), 0.05, {str(path)!r}) is None    # the defaults
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 0, r.stderr[-3000:]
    info = _probe(path)
    assert "480x360" in info and " 30 fps" in info and "Duration: 00:00:00.20" in info, info
