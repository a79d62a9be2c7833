"""Every sweep config (``sweeps/*.toml``, its default parameters) and every shipped parameter
file (``sweeps/params/*.json``, on the config it records, mjxgait.output.shipped) rolls out:
30 ms (3 record samples), 2 candidates (the parameters and a 10 % larger copy), finite,
right shapes, muscles driven, and the controller's parameters reach the body.

CI time: the suite compiles one rollout program per (model, controller, sim settings), and
a program costs 15-60 s on a 2-core CPU at -O0, whatever the duration. Cases with the same
program run in one batched call (module-level cache). A push that starts after the smoke's
end cannot act in it; such a config runs without the push, on its base config's program.
Programs that other CI tests compile anyway (:data:`ELSEWHERE_IN_CI`: their configs' longer
rollouts) run here under ``full_check`` only: measured cold on this 2-core machine, the 17
programs cost 611 CPU-s (652 s wall in one process, shared load), the 10 left in CI 284 s
wall (342 CPU-s; one xdist worker: the file is one unit of ``--dist loadfile``)."""
import dataclasses
import functools
import hashlib
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxgait.body import sim
from mjxgait.output import shipped
from mjxgait.scenario.config import load_config
from mjxgait.scenario.experiment import build_experiment

REPO = Path(__file__).resolve().parents[1]
CONFIGS = sorted(p.stem for p in (REPO / "sweeps").glob("*.toml"))
PARAMS = {p.stem: p for p in sorted((REPO / "sweeps" / "params").glob("*.json"))}
N_REC = 3
SMOKE = [f"duration_s={0.01 * N_REC}"]        # record_dt = 10 ms in every config (asserted)
CASES = [(c, None) for c in CONFIGS] + [(shipped.check_config_name(p), s) for s, p in PARAMS.items()]


#: config -> the CI test (not full_check) that rolls it out: its smoke program, and those it
#: shares (pushes, parameter files of that config), run under full_check only
ELSEWHERE_IN_CI = {"balance": "test_shipped_balance.py", "human_walk": "test_shipped_params.py",
                   "human_walk_cpg": "test_shipped_params.py", "human_walk_compliant": "test_shipped_params.py",
                   "scone_gait10": "test_shipped_params.py", "scone_gait10_push_cma": "test_shipped_params.py",
                   "muscle8_walk": "test_shipped_gait.py",
                   "joint6_walk": "test_architectures_in_rollout.py",
                   "phase4_init": "test_architectures_in_rollout.py",
                   "single_joint": "test_architectures_in_rollout.py"}


@functools.cache
def experiment(config: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")             # skip_s > duration warnings of a 30-ms run
        return build_experiment(load_config(config, SMOKE))


def _digest(*arrays) -> str:
    h = hashlib.sha1()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def model_key(gm) -> tuple:
    """Physical identity of a GaitModel: its compiled MuJoCo model (MJB bytes), muscle
    model and compliant muscles with their parameters."""
    m = gm.mj_model
    buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    leaves = jax.tree_util.tree_leaves(gm.muscle_params)
    return (_digest(buf), type(gm.muscle_model).__name__, _digest(np.asarray(gm.compliant)),
            _digest(*[np.asarray(x) for x in leaves]))


def sim_settings(ex) -> sim.SimConfig:
    cfg = ex.sim_cfg
    if cfg.push and cfg.push[2] >= cfg.duration_s:       # (force, duration, start, ...)
        cfg = dataclasses.replace(cfg, push=())
    return cfg


def program(case) -> tuple:
    ex = experiment(case[0])
    return model_key(ex.gm), type(ex.ctrl).__name__, hash(ex.ctrl), sim_settings(ex)


def candidates(case) -> np.ndarray:
    """(2, n_all) full parameter vectors: the case's parameters and a 10 % larger copy."""
    config, stem = case
    ex = experiment(config)
    th = ex.spec.defaults(free_only=True) if stem is None else ex.spec.load(PARAMS[stem])
    th = np.asarray(th, np.float32)
    return np.asarray(ex.expand(jnp.asarray(np.stack([th, 1.1 * th]))))


@functools.cache
def groups() -> dict:
    out: dict = {}
    for case in CASES:
        out.setdefault(program(case), []).append(case)
    return out


@functools.cache
def rollout_of(key) -> dict:
    """``{case: RolloutResult (numpy) of its 2 candidates}`` of one program, one call."""
    cases = groups()[key]
    ex = experiment(cases[0][0])
    P = np.concatenate([candidates(c) for c in cases])
    res = jax.device_get(sim.rollout_batch(ex.gm, ex.ctrl, sim_settings(ex), P))
    return {c: jax.tree_util.tree_map(lambda a, i=i: a[2 * i:2 * i + 2], res) for i, c in enumerate(cases)}


def test_cases_cover_every_config_and_file():
    assert {c for c, _ in CASES} >= set(CONFIGS) and len(CASES) == len(CONFIGS) + len(PARAMS)
    assert {"human_walk_cpg", "muscle8_fog", "muscle8_parkinson"} <= set(CONFIGS)
    archs = {experiment(c).cfg.controller.arch for c in CONFIGS}
    assert "muscle8_reflex" in archs, archs
    for c in CONFIGS:
        assert experiment(c).sim_cfg.record_dt == pytest.approx(0.01), c
    assert len(groups()) < len(CASES)                     # programs are shared


def _param(case):
    first = groups()[program(case)][0][0]
    marks = [pytest.mark.full_check] if first in ELSEWHERE_IN_CI else []
    return pytest.param(case, marks=marks, id=f"{case[0]}-{case[1]}" if case[1] else case[0])


def test_elsewhere_in_ci_is_true():
    """Each config said to be rolled out by another CI test is named in that test file."""
    shipped_configs = {shipped.check_config_name(p) for p in PARAMS.values()}
    for config, name in ELSEWHERE_IN_CI.items():
        assert config in CONFIGS
        if name == "test_shipped_params.py":          # it re-simulates every shipped file
            assert config in shipped_configs, (config, name)
        else:
            assert f'"{config}"' in (Path(__file__).parent / name).read_text(), (config, name)


@pytest.mark.parametrize("case", [_param(c) for c in CASES])
def test_rollout_smoke(case):
    ex = experiment(case[0])
    r = rollout_of(program(case))[case]
    nq = ex.gm.mj_model.nq
    assert r.traj.joint_angle.shape == (2, N_REC, 6)
    assert r.traj.excitation.shape == r.traj.activation.shape == (2, N_REC, 18)
    assert r.qpos.shape == (2, N_REC, nq)
    np.testing.assert_allclose(r.traj.t[0], 0.01 * np.arange(1, N_REC + 1), rtol=1e-5)
    for name in ("joint_angle", "excitation", "activation", "pelvis_pos", "muscle_force"):
        assert np.all(np.isfinite(getattr(r.traj, name))), name
    assert np.all(np.isfinite(r.qpos))
    assert not np.any(r.metrics.failed)
    assert r.traj.excitation.max() > 0.005                          # the controller drives muscles
    assert r.traj.activation[:, -1].max() > 0.005
    assert np.abs(r.qpos[:, -1] - r.qpos[:, 0]).max() > 1e-4       # the body moves
    # the parameters reach the body: the two candidates differ in drive and in state
    assert np.abs(r.traj.excitation[0] - r.traj.excitation[1]).max() > 1e-4
    assert np.abs(r.qpos[0, -1] - r.qpos[1, -1]).max() > 1e-7
