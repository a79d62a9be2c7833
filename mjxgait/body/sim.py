"""Closed-loop rollout of a spinal controller with the MJX musculoskeletal model.

Time is three nested ``lax.scan``/``fori_loop`` levels::

    record sample (record_dt, e.g. 10 ms)      -> one Trajectory row
      control tick (control_dt, e.g. 5 ms)     -> sensors -> controller.step -> excitation
        physics step (model timestep, 1 ms)    -> harness force -> mjx.step

A candidate that falls (pelvis too low, trunk lean too large) or whose state becomes
non-finite is *frozen*: its MJX state stops changing from that tick on (``jnp.where``
per leaf, no Python control flow), so its metrics are those of the moment of the fall
and a NaN never spreads. ``rollout_batch`` vmaps one rollout over a leading batch of
parameter vectors and splits a large population into chunks (``lax.map``).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjxgait.body import metabolics as met
from mjxgait.body import model as mdl
from mjxgait.body.fibers import compliant_mtu, fiber_state
from mjxgait.body.harness import apply_harness
from mjxgait.body.init_state import INIT_POSES, InitState, ids_of, init_state_mjdata, pose_qpos
from mjxgait.core._mjx import local_device, mjx
from mjxgait.core.batching import map_chunked
from mjxgait.core.controller import Controller
from mjxgait.core.schema import ConfigSchema, HarnessConfig, SimSection, default_of
from mjxgait.core.types import Trajectory


def _sim(name: str):
    """The schema's default of ``sim.<name>``."""
    return default_of(SimSection, name)


@dataclass(frozen=True)
class SimConfig:
    """Static rollout settings (hashable), built from the config's sections by
    :meth:`from_sections`; each default is the schema's (:mod:`mjxgait.core.schema`, where
    every key is documented).

    duration_s: simulated time [s]; control_dt: controller tick [s] (a multiple of the
    model timestep); record_dt: trajectory sampling [s] (a multiple of control_dt);
    fall_height: pelvis height [m] under which the candidate has fallen; max_trunk_lean:
    |trunk angle| [rad] over which it has fallen; init_speed: initial forward pelvis
    speed [m/s]; harness: the ``[harness]`` section (:mod:`mjxgait.body.harness`); init_pose:
    "stand" (the model's keyframe) or "walk" (:data:`~mjxgait.body.init_state.WALK_POSE`,
    right heel strike); remat: wrap each record-sample scan step in ``jax.checkpoint``, so
    reverse mode stores only the carry per record sample and recomputes its ticks (same
    values; memory O(n_records) instead of O(physics steps)); push: () or (force [N],
    duration [s], first [s], interval [s] [, x, z]): horizontal pushes on the pelvis, the
    first backward, then alternating every interval (SCONE's perturbed-gait protocol: 100 N,
    0.2 s, from 3 s, every 2 s), :func:`push_force`; the optional (x, z) [m] is the point of
    application in the pelvis frame (forward, up; default the pelvis COM), SCONE's
    ``position_offset``; init_state: an :class:`~mjxgait.body.init_state.InitState` (named
    joint positions / velocities / activations over ``init_pose``, e.g. SCONE's initial
    state), None = off; record_body: also record the whole-body COM, the toes' COMs, the
    joint speeds and the Wang 2012 effort power (its mean over each record interval) in
    ``aux`` (keys ``body.*``, :func:`body_signals`; SCONE's measures,
    :mod:`mjxgait.analysis.scone_measure`).
    """

    duration_s: float = default_of(ConfigSchema, "duration_s")
    control_dt: float = _sim("control_dt")
    record_dt: float = _sim("record_dt")
    fall_height: float = _sim("fall_height")
    max_trunk_lean: float = _sim("max_trunk_lean")
    init_speed: float = _sim("init_speed")
    harness: HarnessConfig = field(default_factory=HarnessConfig)
    unroll: int = _sim("unroll")
    init_pose: str = _sim("init_pose")
    remat: bool = _sim("remat")
    push: tuple = ()
    init_state: InitState | None = None
    record_body: bool = False

    def __post_init__(self):
        if self.init_pose not in INIT_POSES:
            raise ValueError(f"sim.init_pose must be one of {INIT_POSES}, got {self.init_pose!r}")

    @classmethod
    def from_sections(cls, duration_s: float, sim: SimSection, harness: HarnessConfig,
                      init_state: InitState | None = None) -> SimConfig:
        """The rollout settings of a config: ``duration_s`` [s], its ``[sim]`` and
        ``[harness]`` sections, and the :class:`~mjxgait.body.init_state.InitState` that
        ``sim.init_state`` names (loaded by the caller; None = off). The push protocol is
        on when ``sim.push_force`` > 0; ``sim.scone_measure`` turns on ``record_body``.
        ValueError for a ``sim.push_offset`` that is not [] or [x, z]."""
        if len(sim.push_offset) not in (0, 2):
            raise ValueError(f"sim.push_offset must be [] or [x, z] [m], got {list(sim.push_offset)!r}")
        push = ((sim.push_force, sim.push_duration_s, sim.push_start_s, sim.push_interval_s)
                + tuple(float(x) for x in sim.push_offset)) if sim.push_force > 0 else ()
        return cls(duration_s=duration_s, control_dt=sim.control_dt, record_dt=sim.record_dt,
                   fall_height=sim.fall_height, max_trunk_lean=sim.max_trunk_lean,
                   init_speed=sim.init_speed, harness=harness, unroll=sim.unroll,
                   init_pose=sim.init_pose, remat=sim.remat, push=push, init_state=init_state,
                   record_body=bool(sim.scone_measure))

    def counts(self, timestep: float) -> tuple[int, int, int]:
        """(n_records, ticks per record, physics steps per tick), checked to be integers."""
        def ratio(a, b, what):
            r = a / b
            n = int(round(r))
            if n < 1 or abs(r - n) > 1e-6 * max(1.0, r):
                raise ValueError(f"{what}: {a} is not a positive multiple of {b}")
            return n
        sub = ratio(self.control_dt, timestep, "sim.control_dt vs model timestep")
        ticks = ratio(self.record_dt, self.control_dt, "sim.record_dt vs sim.control_dt")
        n_rec = ratio(self.duration_s, self.record_dt, "duration_s vs sim.record_dt")
        return n_rec, ticks, sub


class Metrics(NamedTuple):
    """Per-candidate outcome (scalars; a batch adds a leading axis)."""

    distance_m: jax.Array      # pelvis x at fall (or end) minus initial x
    fell: jax.Array            # bool: fell before the end
    fall_time_s: jax.Array     # time of the fall, = duration if it did not fall
    failed: jax.Array          # bool: the state became non-finite (NaN/inf)
    work_pos_j: jax.Array      # positive muscle work sum(max(0, P)) dt [J] (thesis §4.3.2)
    duration_s: jax.Array      # simulated time
    metabolic_j: jax.Array     # gross metabolic energy, Bhargava 2004 + basal [J] (body.metabolics)


class RolloutResult(NamedTuple):
    traj: Trajectory
    aux: dict                  # controller signals at record rate, each (T, ...)
    metrics: Metrics
    qpos: jax.Array            # (T, nq) generalised positions at record rate (for rendering)


class _Carry(NamedTuple):
    d: mjx.Data                # physics state (frozen once the candidate is dead)
    s: Any                     # Sensors of d
    cs: Any                    # controller state
    alive: jax.Array           # upright and finite so far
    ok: jax.Array              # no non-finite state so far
    t_fall: jax.Array          # time of the fall (duration if none)
    work: jax.Array            # positive muscle work [J]
    k: jax.Array               # control ticks done
    x0: jax.Array              # initial pelvis x [m] (distance reference)
    lm: jax.Array              # (k,) fibre lengths of the compliant muscles [m]
    mo: Any                    # their MuscleOut at the last physics step
    energy: jax.Array          # gross metabolic energy so far [J]


#: The fields of a scenario row (:mod:`mjxgait.scenario.scenarios`), data in the batch: the
#: forward pelvis speed offset at the start [m/s], the push protocol of :func:`push_force`
#: (force [N], duration [s], first [s], interval [s]; force 0 = none) and gravity (x, y, z)
#: [m/s^2] (a slope is gravity tilted in the sagittal plane, as ``load_model(slope_deg=)``).
SCENARIO_FIELDS = ("speed_offset", "push_force", "push_duration_s", "push_start_s", "push_interval_s",
                   "gravity_x", "gravity_y", "gravity_z")


def scenario_model(gm: "mdl.GaitModel", scen: jax.Array | None):
    """The MJX model under scenario row ``scen`` (its gravity, which is data); the model's own
    for None."""
    m = gm.mjx_model
    if scen is None:
        return m
    return m.replace(opt=m.opt.replace(gravity=scen[5:8].astype(m.opt.gravity.dtype)))


def push_force(push: tuple, t) -> jax.Array:
    """Horizontal pelvis force [N] at time ``t`` [s] of the protocol ``push`` = (F, duration,
    first, interval): -F (backward) during [first, first + duration), +F during the same
    window one interval later, and so on; 0 between pushes and before the first."""
    f, dur, t0, dt = push[:4]
    k = jnp.floor((t - t0) / dt)
    on = (t >= t0) & (t - t0 - k * dt < dur)
    sign = jnp.where(jnp.mod(k, 2) == 0, -1.0, 1.0)
    return jnp.where(on, sign * f, 0.0)


def muscle_present(gm: "mdl.GaitModel") -> np.ndarray:
    """(18,) 1 for a real muscle, 0 for a placeholder (the model's ``<numeric
    name="muscle_present">``, e.g. h0914's bifemsh / rect_fem; all 1 without it)."""
    m = gm.mj_model
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, "muscle_present")
    if i < 0:
        return np.ones(len(gm.muscle_actuator_ids))
    a = m.numeric_adr[i]
    return np.asarray(m.numeric_data[a:a + m.numeric_size[i]], np.float64)


def body_signals(gm: "mdl.GaitModel", d: mjx.Data, toes) -> dict:
    """Whole-body signals of ``sim.record_body`` (SCONE's measures): ``body.com`` (x, z)
    [m] of the whole-body COM, ``body.toes_x`` (2,) x of the toes' COMs [right, left],
    ``body.joint_vel`` (6,) joint velocities [rad/s] (JOINT_NAMES)."""
    return {"body.com": d.subtree_com[0, jnp.asarray([0, 2])], "body.toes_x": d.xipos[toes, 0],
            "body.joint_vel": d.qvel[gm.joint_qvel]}


def _finite(tree) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)
              if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.bool_(True)


def _select(keep_new, new, old):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(keep_new, a, b), new, old)


def initial_data(gm: "mdl.GaitModel", cfg: SimConfig) -> mjx.Data:
    """Start posture ``cfg.init_pose`` with the configured initial forward speed, then the
    named joints, velocities and activations of ``cfg.init_state`` (if any)."""
    if cfg.init_state is None:
        qvel = jnp.zeros(gm.mj_model.nv).at[gm.pelvis_qvel[0]].set(cfg.init_speed)
        return gm.make_data(qpos=pose_qpos(gm, cfg.init_pose), qvel=qvel)
    return mjx.put_data(gm.mj_model, init_state_mjdata(gm, cfg), device=local_device(), impl="jax")


def _stepper(gm: "mdl.GaitModel", ctrl: Controller, cfg: SimConfig, p: jax.Array, scen: jax.Array | None = None):
    """The record-sample scan body ``record(carry, _) -> (carry, (row, aux_row, qpos))`` of
    one candidate with full parameter vector ``p``; ``scen``: its scenario row (:data:`SCENARIO_FIELDS`,
    None = the config's own pushes and the model's gravity)."""
    _, n_ticks, n_sub = cfg.counts(gm.timestep)
    m = scenario_model(gm, scen)
    act_idx = jnp.asarray(gm.muscle_act_adr)
    ctrl_idx = jnp.asarray(gm.muscle_actuator_ids)
    hcfg = cfg.harness
    mass = jnp.asarray(met.muscle_mass(np.asarray(gm.fmax), np.asarray(gm.lopt)), jnp.float32)
    basal = met.basal_rate(gm.body_weight / mdl.G)
    comp = len(gm.compliant) > 0
    mp = jax.tree_util.tree_map(jnp.asarray, gm.muscle_params) if comp else None
    comp_act = jnp.asarray(gm.muscle_act_adr[gm.compliant])
    force_idx = jnp.asarray(gm.compliant_force_ids)
    if cfg.record_body:
        present = jnp.asarray(muscle_present(gm), jnp.float32)
        toes = jnp.asarray(ids_of(gm.mj_model, mujoco.mjtObj.mjOBJ_BODY, ["toes_r", "toes_l"], "body"))
        basal_wang = met.WANG2012_BASAL_W_PER_KG * float(np.sum(gm.mj_model.body_mass))
    push_arm = None
    if len(cfg.push) == 6:                         # point of application (x, z) in the pelvis frame
        push_arm = jnp.asarray([cfg.push[4], 0.0, cfg.push[5]], jnp.float32)

    def physics(_, x):
        d, lm, mo = x
        d = apply_harness(gm, hcfg, d)
        if cfg.push or scen is not None:           # pelvis pushes on top of the harness wrench
            fx = push_force(cfg.push if scen is None else scen[1:5], d.time).astype(d.xfrc_applied.dtype)
            if not hcfg.enabled:
                d = d.replace(xfrc_applied=d.xfrc_applied.at[gm.pelvis_body].set(0.0))
            d = d.replace(xfrc_applied=d.xfrc_applied.at[gm.pelvis_body, 0].add(fx))
            if push_arm is not None:               # moment of the force about the pelvis COM
                pb = gm.pelvis_body
                r = d.xpos[pb] + d.xmat[pb] @ push_arm - d.xipos[pb]
                d = d.replace(xfrc_applied=d.xfrc_applied.at[pb, 3:].add(
                    jnp.cross(r, jnp.stack([fx, 0.0 * fx, 0.0 * fx]))))
        if comp:                                   # elastic tendons: fibre state, then force
            lmt, _ = compliant_mtu(gm, d)
            lm, mo = gm.muscle_model.step(mp, lm, lmt, d.act[comp_act], gm.timestep)
            d = d.replace(ctrl=d.ctrl.at[force_idx].set(-jnp.maximum(mo.tendon_force, 0.0)))
        return mjx.step(m, d), lm, mo

    def tick(c: _Carry, _):
        t = (c.k + 1) * cfg.control_dt
        cs_new, u, aux = ctrl.step(p, c.cs, c.s, c.k * cfg.control_dt)
        u_ok = jnp.all(jnp.isfinite(u))
        u = jnp.clip(jnp.where(u_ok, u, 0.0), 0.0, 1.0)
        d_new = c.d.replace(ctrl=c.d.ctrl.at[ctrl_idx].set(u))
        d_new, lm_new, mo_new = jax.lax.fori_loop(0, n_sub, physics, (d_new, c.lm, c.mo),
                                                  unroll=max(1, min(cfg.unroll, n_sub)))
        finite = _finite((d_new.qpos, d_new.qvel, d_new.act, lm_new)) & _finite(cs_new) & u_ok
        s_new = mdl.sensors(gm, d_new, mo_new if comp else None)
        upright = (s_new.pelvis_pos[1] > cfg.fall_height) & (jnp.abs(s_new.trunk_angle) < cfg.max_trunk_lean)
        step_ok = c.alive & finite                 # frozen from the fall / blow-up on
        d, s, cs, lm, mo = _select(step_ok, (d_new, s_new, cs_new, lm_new, mo_new), (c.d, c.s, c.cs, c.lm, c.mo))
        power = jnp.where(step_ok, mdl.muscle_power(gm, d_new), 0.0)
        work = c.work + jnp.sum(jnp.maximum(power, 0.0)) * cfg.control_dt
        f = fiber_state(gm, d_new, mo_new if comp else None)
        rate = jnp.sum(met.bhargava2004(mass, u, f.fiber_length, f.fiber_velocity,
                                        f.active_force, f.passive_force).total) + basal
        energy = c.energy + jnp.where(step_ok, rate, 0.0) * cfg.control_dt
        if cfg.record_body:
            aux = dict(aux, **body_signals(gm, d_new, toes))
            aux["body.wang2012_w"] = basal_wang + jnp.sum(present * met.wang2012(
                mass, u, d_new.act[act_idx], f.fiber_length, f.fiber_velocity, f.tendon_force, f.active_force))
        now_dead = c.alive & ~(finite & upright)
        return _Carry(d, s, cs, c.alive & finite & upright, c.ok & (finite | ~c.alive),
                      jnp.where(now_dead, t, c.t_fall), work, c.k + 1, c.x0, lm, mo, energy), (u, aux)

    def record(c: _Carry, _):
        c, (u, aux) = jax.lax.scan(tick, c, None, length=n_ticks)
        s = c.s
        row = Trajectory(
            t=c.k * cfg.control_dt, joint_angle=s.joint_angle, excitation=u[-1],
            activation=c.d.act[act_idx], grf_heel=s.grf_heel, grf_toe=s.grf_toe,
            pelvis_pos=s.pelvis_pos, pelvis_vel=s.pelvis_vel, trunk_angle=s.trunk_angle,
            muscle_force=s.muscle_force, muscle_power=mdl.muscle_power(gm, c.d), alive=c.alive,
            metabolic_energy=c.energy)
        aux_row = jax.tree_util.tree_map(lambda a: a[-1], aux)
        if cfg.record_body:                        # the mean power over the record interval
            aux_row["body.wang2012_w"] = jnp.mean(aux["body.wang2012_w"], axis=0)
        return c, (row, aux_row, c.d.qpos)

    return record


def rollout_start(gm: "mdl.GaitModel", ctrl: Controller, cfg: SimConfig, p: jax.Array,
                  data0: mjx.Data | None = None, scen: jax.Array | None = None) -> _Carry:
    """The carry of one candidate at t = 0 (``data0`` default: :func:`initial_data`); with a
    scenario row ``scen`` (:data:`SCENARIO_FIELDS`) its forward pelvis speed is offset by
    ``scen[0]`` [m/s] and the state made consistent (``mjx.forward`` under its gravity)."""
    if abs(ctrl.dt - cfg.control_dt) > 1e-9:
        raise ValueError(f"controller dt {ctrl.dt} != sim.control_dt {cfg.control_dt}")
    d0 = initial_data(gm, cfg) if data0 is None else data0
    if scen is not None:
        iv = gm.pelvis_qvel[0]
        d0 = mjx.forward(scenario_model(gm, scen), d0.replace(qvel=d0.qvel.at[iv].add(scen[0].astype(d0.qvel.dtype))))
    p_ok = jnp.all(jnp.isfinite(p))            # a non-finite parameter fails the candidate
    lm, mo = initial_fibers(gm, d0)
    return _Carry(d0, mdl.sensors(gm, d0, mo), ctrl.init(p), p_ok, p_ok, jnp.float32(cfg.duration_s),
                  jnp.float32(0.0), jnp.int32(0), d0.qpos[gm.pelvis_qpos[0]], lm, mo, jnp.float32(0.0))


def initial_fibers(gm: "mdl.GaitModel", d0: mjx.Data):
    """(k,) fibre lengths [m] and MuscleOut of the compliant muscles in static equilibrium
    at ``d0`` (its MTU lengths and activations); (0,) arrays without compliant muscles."""
    if not len(gm.compliant):
        z = jnp.zeros(0, jnp.float32)
        return z, None
    mp = jax.tree_util.tree_map(jnp.asarray, gm.muscle_params)
    lmt = d0.ten_length[gm.compliant_tendon_ids]
    a = d0.act[gm.muscle_act_adr[gm.compliant]]
    lm = gm.muscle_model.init(mp, lmt, a)
    return lm, gm.muscle_model.output(mp, lm, jnp.zeros_like(lm), lmt, a)


def rollout_advance(gm: "mdl.GaitModel", ctrl: Controller, cfg: SimConfig, p: jax.Array, carry: _Carry,
                    n_records: int, scen: jax.Array | None = None):
    """Continue one candidate by ``n_records`` record samples (static int):
    ``(carry, (Trajectory, aux, qpos))`` with a leading time axis of n_records. Chaining
    advances gives exactly the samples of one longer rollout. ``scen``: its scenario row."""
    body = _stepper(gm, ctrl, cfg, p, scen)
    if cfg.remat:
        body = jax.checkpoint(body)
    return jax.lax.scan(body, carry, None, length=int(n_records))


def rollout_metrics(gm: "mdl.GaitModel", cfg: SimConfig, carry: _Carry) -> Metrics:
    """Metrics of a carry (at the end of a rollout, or at a stage boundary)."""
    return Metrics(
        distance_m=carry.d.qpos[gm.pelvis_qpos[0]] - carry.x0, fell=~carry.alive & carry.ok,
        fall_time_s=carry.t_fall, failed=~carry.ok, work_pos_j=carry.work,
        duration_s=jnp.float32(cfg.duration_s), metabolic_j=carry.energy)


def rollout(gm: "mdl.GaitModel", ctrl: Controller, cfg: SimConfig, p: jax.Array,
            data0: mjx.Data | None = None, scen: jax.Array | None = None) -> RolloutResult:
    """Simulate one candidate. ``p``: full controller parameter vector (ctrl.spec.n_all,);
    ``scen``: a scenario row (:data:`SCENARIO_FIELDS`; None = the config's own).

    Returns a :class:`RolloutResult` whose trajectory has ``n_records`` samples.
    Pure: same inputs give the same outputs.
    """
    n_rec = cfg.counts(gm.timestep)[0]
    c = rollout_start(gm, ctrl, cfg, p, data0, scen)
    c, (traj, aux, qpos) = rollout_advance(gm, ctrl, cfg, p, c, n_rec, scen)
    return RolloutResult(traj, aux, rollout_metrics(gm, cfg, c), qpos)


@functools.lru_cache(maxsize=32)
def make_rollout_fn(gm: "mdl.GaitModel", ctrl: Controller, cfg: SimConfig, chunk: int = 0):
    """Jitted ``P (B, n_all) -> RolloutResult`` with a leading batch axis on every leaf.

    ``chunk > 0`` evaluates the batch ``chunk`` candidates at a time (``lax.map`` with
    ``batch_size``), bounding device memory for large populations. Cached per
    (model, controller, config, chunk) so repeated calls never recompile.
    """
    one = functools.partial(rollout, gm, ctrl, cfg)
    return jax.jit(lambda P: map_chunked(one, P, chunk))


def rollout_batch(gm: "mdl.GaitModel", ctrl: Controller, cfg: SimConfig, P, chunk: int = 0) -> RolloutResult:
    """Batched rollout over full parameter vectors ``P`` of shape (B, n_all)."""
    P = jnp.asarray(P, jnp.float32)
    if P.ndim != 2 or P.shape[1] != ctrl.spec.n_all:
        raise ValueError(f"P must have shape (batch, {ctrl.spec.n_all}), got {P.shape}")
    return make_rollout_fn(gm, ctrl, cfg, int(chunk))(P)
