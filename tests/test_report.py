"""summary.json of one short run (mjxgait.output.report): the reference it was scored against
(path and SHA-256, read through MJXGAIT_REFERENCE by the one loader) and every gait number
from the one event system."""
import hashlib
import json
import shutil

from mjxgait.analysis.reference import DEFAULT_REFERENCE_FILE


def test_summary_records_the_reference_and_one_event_system(tmp_path, monkeypatch):
    from mjxgait.output.report import evaluate_one, write_outputs
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    copy = tmp_path / "my_reference.npz"
    shutil.copy(DEFAULT_REFERENCE_FILE, copy)
    monkeypatch.setenv("MJXGAIT_REFERENCE", str(copy))
    ex = build_experiment(load_config("default", ["duration_s=0.3", "objective.skip_s=0.1"]))
    ev = evaluate_one(ex, ex.initial_theta())
    s = write_outputs(ex, ev, tmp_path / "run", figures=False, video=False)
    assert s["reference"] == {"path": str(copy.resolve()),
                              "sha256": hashlib.sha256(copy.read_bytes()).hexdigest()}
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["reference"] == s["reference"]
    g = s["gait"]
    for k in ("period_s", "stride_length_m", "cadence_steps_min", "double_support", "step_asymmetry"):
        assert s[k] == g[k], k
    assert s["n_strides"] == g["n_strides"][0]
    # the thesis's clinical row re-measures the same run with the experiment's reference and body
    from mjxgait.output.thesis import gait_row
    row = gait_row(ev, skip_s=0.1)
    assert row["cadence_steps_min"] == g["cadence_steps_min"] and row["fell"] is s["fell"]


def test_figures_per_gait_cycle_beside_the_time_series_and_the_video_quality(tmp_path, monkeypatch):
    """joint_angles.png and muscles.png are drawn per gait cycle (the strides of the gait
    events), their time series go to joint_angles_time.png and muscles_time.png, all listed
    in summary["figures"]; the video is rendered at the config's output.video_quality
    (default "fast"; "full" is the old look)."""
    from mjxgait.output import report
    from mjxgait.scenario.config import load_config
    from mjxgait.scenario.experiment import build_experiment
    assert load_config("default", ["output.video_quality=full"]).output.video_quality == "full"
    seen = {}

    def fake_video(model, qpos, record_dt, path, fps=30, **kw):
        seen.update(kw, fps=fps)
        return "not rendered in this test"

    monkeypatch.setattr(report, "render_video", fake_video)
    ex = build_experiment(load_config("default", ["duration_s=0.3", "objective.skip_s=0.1"]))
    ev = report.evaluate_one(ex, ex.initial_theta())
    out = tmp_path / "run"
    s = report.write_outputs(ex, ev, out, figures=True, video=True)
    figs = s["figures"]
    assert figs["joint_angles"] == "joint_angles.png" and figs["joint_angles_time"] == "joint_angles_time.png"
    assert figs["muscles"] == "muscles.png" and figs["muscles_time"] == "muscles_time.png"
    assert all((out / f).stat().st_size > 1000 for f in figs.values())
    assert seen == {"quality": "fast", "fps": 30} and s["video"] is None
