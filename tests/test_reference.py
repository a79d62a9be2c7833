"""Reference data: shipped file, loaders, §4.2 preprocessing, malformed input."""
import importlib.util
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest

from mjxgait.analysis import reference as R
from mjxgait.analysis import reference_sources as S
from mjxgait.core.types import JOINT_NAMES, MUSCLE_NAMES

ROOT = Path(__file__).resolve().parents[1]
# the project's shared folder sits beside the checkout (also in CI)
SHARED = next((p for p in (ROOT.parent / "shared" / "data", Path("/work/shared/data")) if p.is_dir()),
              ROOT.parent / "shared" / "data")


@pytest.fixture(scope="module")
def ref():
    return R.load_default_reference()


def test_shipped_reference_content(ref):
    names = [*JOINT_NAMES, *(f"emg.{m}" for m in MUSCLE_NAMES), "grf.vertical_r", "grf.vertical_l"]
    assert ref.signal_names == tuple(names)
    assert ref.mean.shape == ref.std.shape == (26, 100)
    np.testing.assert_allclose(ref.phase, np.arange(100) / 100, atol=1e-6)
    assert abs(ref.stride_time_s - 1.0464) < 1e-3 and abs(ref.speed_m_s - 1.3175) < 1e-3
    assert abs(ref.stride_length_m - 1.377) < 1e-3 and 0.6 < ref.toe_off_frac < 0.7
    hip, knee, ankle = (ref.mean[ref.index(f"{j}_r")] for j in ("hip", "knee", "ankle"))
    # radians, OpenSim signs: hip flexed at IC, knee never hyper-extended, swing flexion ~ -66 deg
    assert 0.35 < hip[0] < 0.6 and hip.min() < -0.1
    assert knee.max() < 0 and -1.25 < knee.min() < -1.05
    assert np.abs(ankle).max() < 0.5
    emg = ref.mean[6:24]
    np.testing.assert_allclose(emg.max(-1), 1.0, atol=1e-6)
    assert emg.min() >= 0
    # left = right shifted by half a cycle
    np.testing.assert_allclose(ref.mean[3:6], np.roll(ref.mean[0:3], -50, axis=-1), atol=1e-7)
    np.testing.assert_allclose(ref.mean[15:24], np.roll(ref.mean[6:15], -50, axis=-1), atol=1e-7)
    # soleus active in stance (first 60 %), tibialis anterior around IC and swing
    sol, ta = ref.mean[ref.index("emg.soleus_r")], ref.mean[ref.index("emg.tib_ant_r")]
    assert 20 <= np.argmax(sol) <= 55 and np.mean(sol[70:95]) < 0.3
    assert ta[:5].mean() > 0.5
    # provenance flags the secondary source; std only where strides exist
    for m in ("glut_max", "iliopsoas", "bifemsh"):
        i = ref.index(f"emg.{m}_r")
        assert "SECONDARY" in ref.provenance[i] and np.all(np.isnan(ref.std[i]))
    assert np.all(np.isfinite(ref.std[:6])) and np.all(ref.std[:6] > 0)


def test_select_resample_pytree(ref):
    sub = ref.select(["knee_r", "emg.soleus_l"])
    assert sub.signal_names == ("knee_r", "emg.soleus_l") and sub.mean.shape == (2, 100)
    np.testing.assert_array_equal(sub.mean[0], ref.mean[1])
    with pytest.raises(ValueError, match="unknown reference signal"):
        ref.select(["elbow_r"])
    r2 = sub.resample(200)
    np.testing.assert_allclose(r2.mean[:, ::2], sub.mean, atol=1e-6)
    out = jax.jit(lambda r: r.mean.sum())(sub)                     # a pytree: passes through jit
    assert np.isclose(float(out), sub.mean.sum(), rtol=1e-5)


def test_shipped_reference_without_shared_data(tmp_path):
    """Load and score in a fresh interpreter that refuses any access to /work/shared."""
    code = textwrap.dedent("""
        import sys
        def hook(ev, args):
            if ev == "open" and args and "shared/data" in str(args[0]):
                raise PermissionError("shared data hidden: " + str(args[0]))
        sys.addaudithook(hook)
        import numpy as np
        from mjxgait.analysis.reference import load_default_reference
        from mjxgait.analysis.score import xcorr
        r = load_default_reference(["hip_r", "knee_r"])
        s = np.tile(r.mean, (1, 3))[None]
        print(float(xcorr(s, r, 0.01, np.array([1.0]), 10)[0][0]))
    """)
    env = {"JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert float(p.stdout.strip().splitlines()[-1]) > 0.99


def test_missing_or_bad_reference_file(tmp_path, monkeypatch):
    monkeypatch.setenv("MJXGAIT_REFERENCE", str(tmp_path / "nope.npz"))
    with pytest.raises(ValueError, match="not found"):
        R.load_default_reference()
    bad = tmp_path / "bad.npz"
    bad.write_text("not an npz")
    with pytest.raises(ValueError, match="not a reference npz"):
        R.load_reference(bad)
    np.savez(tmp_path / "partial.npz", phase=np.zeros(3))
    with pytest.raises(ValueError, match="missing fields"):
        R.load_reference(tmp_path / "partial.npz")


def test_loaded_reference_records_its_file(ref, tmp_path, monkeypatch):
    import hashlib
    assert ref.path == str(R.DEFAULT_REFERENCE_FILE.resolve())
    assert ref.sha256 == hashlib.sha256(R.DEFAULT_REFERENCE_FILE.read_bytes()).hexdigest()
    sub = ref.select(["knee_r"]).resample(50)
    assert (sub.path, sub.sha256) == (ref.path, ref.sha256)
    R.save_reference(ref, tmp_path / "r.npz")
    monkeypatch.setenv("MJXGAIT_REFERENCE", str(tmp_path / "r.npz"))   # the loader reads it
    assert R.load_default_reference().path == str((tmp_path / "r.npz").resolve())


def test_save_load_roundtrip(ref, tmp_path):
    R.save_reference(ref, tmp_path / "r.npz")
    r2 = R.load_reference(tmp_path / "r.npz")
    assert r2.signal_names == ref.signal_names and r2.provenance == ref.provenance
    np.testing.assert_array_equal(r2.mean, ref.mean)


# ----------------------------------------------------------------------- loaders
def write(p, text):
    p.write_text(textwrap.dedent(text).lstrip())
    return p


def test_phase_csv_loader(tmp_path):
    p = write(tmp_path / "ok.csv", """
        phase_pct,a_mean,a_std
        0,1,0.1
        25,2,0.2
        50,3,0.3
        75,4,0.4
    """)
    t = S.load_phase_csv(p, n_rows=4, required=["a_mean"])
    np.testing.assert_allclose(t["phase"], [0, 0.25, 0.5, 0.75])
    m, s = S.mean_std_columns(t, ["a"])
    np.testing.assert_allclose(m, [[1, 2, 3, 4]]) and np.testing.assert_allclose(s[0, -1], 0.4)
    with pytest.raises(ValueError, match="missing mean/std"):
        S.mean_std_columns(t, ["b"])


@pytest.mark.parametrize("body,kw,msg", [
    ("phase_pct,a\n0,1\n50,x\n60,1\n70,1\n", {}, "non-numeric"),
    ("phase_pct,a\n0,1\n50,2\n60,1\n70,1\n", {"required": ["b_mean"]}, "missing columns"),
    ("phase_pct,a\n0,1\n50,2\n60,1\n70,1\n", {"n_rows": 100}, "expected 100 rows"),
    ("phase_pct,a\n0,1,3\n50,2\n60,1\n70,1\n", {}, "fields"),
    ("time,a\n0,1\n50,2\n60,1\n70,1\n", {}, "first column"),
    ("phase_pct,a\n0,1\n50,2\n40,1\n70,1\n", {}, "increase"),
    ("phase_pct,a\n0,1\n50,nan\n60,1\n70,1\n", {}, "non-finite"),
    ("", {}, "empty"),
])
def test_phase_csv_malformed(tmp_path, body, kw, msg):
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(ValueError, match=msg):
        S.load_phase_csv(p, **kw)


def test_mot_loader(tmp_path):
    p = write(tmp_path / "ik.mot", """
        Coordinates
        version=1
        nRows=3
        nColumns=3
        inDegrees=yes
        endheader
        time\thip_flexion_r\tknee_angle_r
        0.00\t10.0\t-5.0
        0.01\t11.0\t-6.0
        0.02\t12.5\t-7.0
    """)
    d = S.load_mot(p)
    np.testing.assert_allclose(d["time"], [0, 0.01, 0.02])
    np.testing.assert_allclose(d["knee_angle_r"], [-5, -6, -7]) and float(d["_in_degrees"]) == 1
    with pytest.raises(ValueError, match="endheader"):
        S.load_mot(write(tmp_path / "a.mot", "time a\n0 1\n"))
    with pytest.raises(ValueError, match="'time'"):
        S.load_mot(write(tmp_path / "b.mot", "endheader\nt a\n0 1\n"))
    with pytest.raises(ValueError, match="non-numeric"):
        S.load_mot(write(tmp_path / "c.mot", "endheader\ntime a\n0 1\n0.1 abc\n"))
    with pytest.raises(ValueError, match="not found"):
        S.load_mot(tmp_path / "missing.mot")


# ------------------------------------------------------------------ preprocessing
def test_resample_and_period():
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 3.0, 900))
    x = np.sin(2 * np.pi * t / 1.1424)
    tn, xn = R.resample_uniform(t, x, 0.0007)                      # thesis: dt = 0.7 ms
    assert np.allclose(np.diff(tn), 0.0007)
    assert np.max(np.abs(xn - np.sin(2 * np.pi * tn / 1.1424))) < 1e-2   # linear interp. error
    assert abs(R.estimate_period(xn, 0.0007, 0.8, 2.0) - 1.1424) < 2e-3


def test_blend_and_close_cycle():
    n, extra = 100, 30
    ph = np.arange(n + extra) / n
    x = np.sin(2 * np.pi * ph) + 0.3 * ph                          # drifting, not periodic
    jump_raw = abs(x[n - 1] - x[0])
    y = R.blend_periodic(x, n)
    assert y.shape == (n,)
    assert abs(y[0] - x[n]) < 1e-12                                 # continues the end
    step = np.abs(np.diff(np.concatenate([y, y[:1]])))
    assert step.max() < 0.1 < jump_raw                              # no wrap-around jump
    np.testing.assert_allclose(y[extra:], x[extra:n])               # rest untouched
    with pytest.raises(ValueError):
        R.blend_periodic(x[:n], n)
    c = R.close_cycle(x[: n + 1], 0.1)
    assert abs(c[-1] - c[0]) < 1e-12 and np.allclose(c[:85], x[:85])


def test_symmetrise_half_shift():
    ph = np.arange(100) / 100
    right = np.sin(2 * np.pi * ph) + 0.2 * np.cos(4 * np.pi * ph)
    r, l = R.symmetrise(right)
    np.testing.assert_allclose(l, R.periodic_interp(right, ph + 0.5), atol=1e-12)
    left_measured = R.half_shift(right) + 0.1                       # asymmetric offset
    r2, l2 = R.symmetrise(right, left_measured)
    np.testing.assert_allclose(r2, right + 0.05, atol=1e-12)        # averaged legs
    np.testing.assert_allclose(l2, R.half_shift(r2), atol=1e-12)
    np.testing.assert_allclose(R.half_shift(np.arange(5.0)), [2.5, 3.5, 2.0, 0.5, 1.5])  # odd n: interpolated, wraps


def test_myoassist_conversion():
    tab = {f"{p}_{j}": np.array([v]) for p in ("ipsi", "contra")
           for j, v in (("hip", 150.0), ("knee", 170.0), ("ankle", 80.0))}
    out = S.myoassist_to_opensim_deg(tab)
    assert out["hip_r"][0] == 30.0 and out["knee_r"][0] == -10.0 and out["ankle_l"][0] == 10.0


@pytest.mark.skipif(not (SHARED / "falisse2019_subject1_walking").is_dir(), reason="shared data absent")
def test_build_matches_shipped(ref, tmp_path):
    spec = importlib.util.spec_from_file_location("build_reference", ROOT / "scripts" / "build_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    built = mod.build_reference(SHARED)
    assert built.signal_names == ref.signal_names
    np.testing.assert_allclose(built.mean, ref.mean, atol=1e-6)
    np.testing.assert_allclose(built.std, ref.std, atol=1e-6)
    # the stride mean agrees with the published mean table (in the cycle interior)
    kin = S.load_phase_csv(SHARED / "falisse2019_subject1_walking" / "kinematics_mean_std.csv")
    knee = np.deg2rad(kin["knee_angle_mean"])
    np.testing.assert_allclose(R.periodic_interp(built.mean[1], np.linspace(0, 1, 100)[10:80]),
                               knee[10:80], atol=2e-3)
    assert mod.main(["--data", str(tmp_path / "none"), "--out", str(tmp_path / "x.npz")]) == 2


def test_reference_from_mot(ref, tmp_path):
    """§4.2 pipeline on an uneven, drifting 1.6-s segment built from the shipped cycle."""
    rng = np.random.default_rng(0)
    P, t_ic = 1.1424, 0.05
    t = np.cumsum(rng.uniform(0.0004, 0.001, 2400))
    t = t[t < 1.6 + t_ic]
    ph = (t - t_ic) / P
    cols = {}
    for s, off in (("r", 0.0), ("l", 0.5)):
        for j, c in (("hip", "hip_flexion"), ("knee", "knee_angle"), ("ankle", "ankle_angle")):
            cols[f"{c}_{s}"] = np.rad2deg(R.periodic_interp(ref.mean[ref.index(f"{j}_r")], ph - off)) + 2.0 * (t - t_ic)
    names = ["time", *cols]
    lines = ["walk", "inDegrees=yes", "endheader", "\t".join(names)]
    lines += ["\t".join(f"{v:.6f}" for v in row) for row in zip(t, *cols.values())]
    p = tmp_path / "walk.mot"
    p.write_text("\n".join(lines) + "\n")
    r = S.reference_from_mot(p, t_ic=t_ic, dt=0.0007)
    assert abs(r.stride_time_s - P) < 0.01
    assert r.signal_names == JOINT_NAMES and np.all(np.isnan(r.std))
    err = np.abs(r.mean - ref.mean[:6])
    assert err.max() < 0.04, err.max(1)          # drift of 2 deg/s blended away, shape kept
    np.testing.assert_allclose(r.mean[3:], R.half_shift(r.mean[:3]), atol=1e-9)
    with pytest.raises(ValueError, match="shorter than one period"):
        S.reference_from_mot(p, t_ic=1.0, period=P)
    q = write(tmp_path / "few.mot", "endheader\ntime hip_flexion_r\n0 1\n0.1 2\n")
    with pytest.raises(ValueError, match="missing columns"):
        S.reference_from_mot(q)
