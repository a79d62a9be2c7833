"""Gradient study (issue 16 item 1): how good are gradients of the rollout, per problem?

For every cell (problem x horizon x variant) and ``--seeds`` seeds it measures, at the
cell's start point z0 (shipped or default parameters, in the unbounded z space of
:func:`mjxgait.optimize.to_bounded`; seed s starts at ``z0 + 1e-3 xi_s``):

estimators of the gradient of the smoothed loss (each K rollouts per seed unless noted):
  ``fo``         reverse mode through the rollout (``jax.checkpoint`` per record sample), 1 rollout
  ``fo_smooth``  mean of reverse-mode gradients at ``z + sigma eps_k`` (Gaussian smoothing), K
  ``jvp``        forward mode: (1/K) sum_k (grad . v_k) v_k, v_k ~ N(0, I), K jvp rollouts
  ``es``         antithetic ES: (1/(K/2)) sum (L(z + sigma e) - L(z - sigma e)) / (2 sigma) e, K
  ``fo_ms``      (cells with ``ms``) multiple shooting / truncated backprop: the horizon cut in
                 segments restarted from the nominal states (stop_gradient), 1 rollout
  ``random``     N(0, I) "gradient" (the null: what Adam's step size gives by chance), 0
and, for the optimisation budget only, ``cma``: CMA-ES (evosax) continuation from z0 with
population K and step ``sigma``.

Per estimator and seed: cosine with the reference gradient (antithetic ES with ``--ref-pairs``
pairs at the same sigma, at z0; its split-half cosine says how well the reference itself is
known), gradient norm, non-finite fraction; across seeds the relative spread
``sqrt(mean ||g_s - mean g||^2) / ||mean g||``; then ``--steps`` Adam steps (optax
clip_by_global_norm(1) + adam(lr), as :func:`mjxgait.refine.refine`) per estimator (``cma``:
``--steps`` generations), and the exact (unsmoothed) loss before / after: the improvement,
with its cost in rollouts, simulated seconds and wall seconds (after compile; compile
times are recorded separately).

Loss (lower is better): ``-fitness`` of the config's objective (smoothed xcorr, temperature
0.02, for the gradients; exact for the improvement), except ``single_joint`` (its config
scores only ``alive``): a frequency + amplitude fit of the hip angle, see :func:`freq_amp`.

    python scripts/research/gradient_study.py --out cpu.json [--cells NAME,...] [--seeds 10] [--K 4]
    python scripts/research/gradient_study.py --smoke --out smoke.json     # tiny, end to end

Writes JSON with every raw number; ``scripts/research/gradient_table.py`` turns it into the table of
docs/gradients.md.
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

# the CLIs' process settings, before jax is imported: CPU scheduler fix, and a persistent
# compilation cache (GRADIENT_STUDY_CACHE, default a fresh folder next to --out, so each
# program's first compile in a study is a real one; a cell whose program already appeared in
# an earlier cell loads it: its compile time then reads as a load time)
_flag = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
if _flag not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _flag).strip()
os.environ.setdefault("MUJOCO_GL", "disable")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

from mjxgait import build_experiment, load_config  # noqa: E402


def _mod(old: str, new: str):
    """Module ``mjxgait.<new>`` (layered layout) or ``mjxgait.<old>`` (flat)."""
    try:
        return importlib.import_module(f"mjxgait.{new}")
    except ImportError:
        return importlib.import_module(f"mjxgait.{old}")


sim = _mod("sim", "body.sim")
_opt = _mod("optimize", "search.bounds")
to_bounded, to_unbounded = _opt.to_bounded, _opt.to_unbounded

SMOOTH_T = 0.02          # xcorr softmax temperature of the differentiated loss (as the sweep's refine)
NAN_LOSS = 1e3           # loss of a failed (NaN) candidate
SOFT_SOLREF = (0.05, 1.0)   # [time constant s, damping ratio] of the softened contact


@dataclasses.dataclass
class Cell:
    """One study cell. ``horizon``: differentiated / searched rollout [s]; ``exact_horizon``:
    the exact loss's rollout [s] (> horizon: the short-horizon variant); ``soft``: first-order
    estimators use a softer contact (:data:`SOFT_SOLREF`), everything else the real model;
    ``ms``: also the truncated (multiple-shooting) reverse-mode estimator ``fo_ms``."""

    name: str
    config: str
    horizon: float
    overrides: tuple = ()
    loss: str = "fitness"
    exact_horizon: float | None = None
    soft: bool = False
    ms: bool = False
    params: str | None = None   # a sweeps/params JSON; default: the config's shipped, else defaults


HUMAN = ("optimizer.fidelity.stages_s=[]", "optimizer.fidelity.keep=[]")


def all_cells() -> list[Cell]:
    """Every cell, cheapest-first within a config so that a run cut short still covers each
    problem: single joint, the human walk and its variants, open loop, the CPG walk, joint6,
    then the longer horizons. The CPU run of docs/gradients.md ran the first five."""
    sj = [Cell("single_joint@1s", "single_joint", 1.0, loss="freq_amp")]
    hw = [Cell("human_walk@0.5s", "human_walk", 0.5, HUMAN),
          Cell("human_walk@1s+ms2", "human_walk", 1.0, HUMAN, ms=True),
          Cell("human_walk@0.5s->1s", "human_walk", 0.5, HUMAN, exact_horizon=1.0),
          Cell("human_walk@0.5s+soft", "human_walk", 0.5, HUMAN, soft=True)]
    more = [Cell("single_joint@2s", "single_joint", 2.0, loss="freq_amp"),
            Cell("human_walk@2s+ms4", "human_walk", 2.0, HUMAN, ms=True),
            Cell("human_walk@0.5s->2s", "human_walk", 0.5, HUMAN, exact_horizon=2.0),
            Cell("human_walk@1s+soft", "human_walk", 1.0, HUMAN, soft=True),
            Cell("openloop@2s", "default", 2.0, ("objective.weights={xcorr=1.0, joint_rmse=1.0}",))]
    cpg = [Cell(f"human_walk_cpg@{h:g}s", "human_walk_cpg", h, HUMAN) for h in (0.5, 1.0, 2.0)]
    j6 = [Cell("joint6@2s", "joint6_walk", 2.0, ("objective.skip_s=0.5",))]
    long = [Cell("human_walk@5s", "human_walk", 5.0, HUMAN, ms=True), Cell("human_walk_cpg@5s", "human_walk_cpg", 5.0, HUMAN)]
    return [*sj, *hw, *more, *cpg, *j6, *long]


def smoke_cells() -> list[Cell]:
    """Two tiny cells that between them take every code path (the loss of a freq/amp fit,
    the walking objective, soft contact, truncation, a longer exact horizon)."""
    return [Cell("single_joint@0.5s", "single_joint", 0.5, loss="freq_amp"),
            Cell("human_walk@1s+soft+ms->1.5s", "human_walk", 1.0, HUMAN, exact_horizon=1.5,
                 soft=True, ms=True)]


# -- losses ---------------------------------------------------------------------------------
def experiment(cell: Cell, horizon: float, remat: bool = False, soft: bool = False):
    cfg = load_config(cell.config, list(cell.overrides) + [f"duration_s={horizon}", f"sim.remat={str(remat).lower()}"])
    ex = build_experiment(cfg)
    if soft:
        ex = dataclasses.replace(ex, gm=soften_contact(ex.gm))
    return ex


def soften_contact(gm, solref=SOFT_SOLREF):
    """A copy of ``gm`` whose MJX model gives every geom the (time constant [s], damping
    ratio) ``solref`` — foot spheres and floor, so every foot contact; joint limits keep theirs.
    The C model (``mj_model``) is unchanged: only the differentiated rollout sees it."""
    m = gm.mjx_model
    sr = np.broadcast_to(np.asarray(solref, np.asarray(m.geom_solref).dtype), m.geom_solref.shape).copy()
    return dataclasses.replace(gm, mjx_model=m.replace(geom_solref=sr))


def freq_amp(traj, target, dt, skip_s):
    """(B,) frequency + amplitude fit of the right hip angle (smooth, no event detection):
    A = RMS of the centred angle [rad], w = RMS(dA/dt) / A [rad/s] (exact for a sinusoid);
    loss = (A / A* - 1)^2 + (w / w* - 1)^2 with ``target = (A*, w*)``, samples after skip_s."""
    q = traj.joint_angle[:, int(round(skip_s / dt)):, 0]           # (B, T') hip_r
    q = q - jnp.mean(q, axis=1, keepdims=True)
    a = jnp.sqrt(jnp.mean(q ** 2, axis=1) + 1e-12)
    w = jnp.sqrt(jnp.mean((jnp.diff(q, axis=1) / dt) ** 2, axis=1) + 1e-12) / a
    return (a / target[0] - 1.0) ** 2 + (w / target[1] - 1.0) ** 2


def score_fn(ex, cell: Cell, target):
    """``f(traj (B, T, ...), failed (B,)) -> (smooth loss (B,), exact loss (B,))`` of a
    rollout's trajectory at the horizon of ``ex``; NaN (failed) -> NAN_LOSS."""
    dt = ex.sim_cfg.record_dt

    def f(traj, failed):
        if cell.loss == "freq_amp":
            ls = freq_amp(traj, target, dt, min(0.5, ex.cfg.duration_s / 4))
            ls = le = jnp.where(failed, jnp.nan, ls)
        else:
            res = sim.RolloutResult(traj, {}, _FailedOnly(failed), None)
            ls = -ex.score(res, smooth_temperature=SMOOTH_T)[0]
            le = -ex.score(res)[0]
        return jnp.nan_to_num(ls, nan=NAN_LOSS), jnp.nan_to_num(le, nan=NAN_LOSS)
    return f


class _FailedOnly:
    """The one metric :meth:`Experiment.score` reads."""

    def __init__(self, failed):
        self.failed = failed


def _split(tree):
    """Float leaves and the others (ints, bools) of a pytree, and what merges them back."""
    leaves, td = jax.tree.flatten(tree)
    fl = tuple(bool(jnp.issubdtype(x.dtype, jnp.floating)) for x in leaves)
    return ([x for x, f in zip(leaves, fl) if f], [x for x, f in zip(leaves, fl) if not f]), (td, fl)


def _merge(fs, is_, meta):
    td, fl = meta
    fi, ii = iter(fs), iter(is_)
    return jax.tree.unflatten(td, [next(fi) if f else next(ii) for f in fl])


class Engine:
    """The rollout of one config cut in segments of ``seg_s`` seconds, each a compiled
    program (forward, its VJP, its JVP; batch ``B`` candidates), chained from Python: any
    horizon that is a multiple of ``seg_s`` reuses the same programs (compile once per
    config), the trajectory is exactly that of one rollout, and the reverse pass runs segment
    by segment from the stored boundary carries (``jax.checkpoint`` at segment level, and
    per record sample inside: ``SimConfig.remat``). ``soft``: the MJX model with
    :func:`soften_contact`. Works in z space: ``Z (B, n_free)``."""

    def __init__(self, cell: Cell, seg_s: float, B: int, soft: bool = False):
        ex = experiment(cell, seg_s, remat=True, soft=soft)
        self.ex, self.seg_s, self.B = ex, seg_s, B
        gm, ctrl, cfg = ex.gm, ex.ctrl, ex.sim_cfg
        self.L = cfg.counts(gm.timestep)[0]
        lo, hi = jnp.asarray(ex.spec.lower()), jnp.asarray(ex.spec.upper())
        P = lambda z: ex.expand(to_bounded(z, lo, hi))
        z1 = jnp.zeros((ex.spec.n_free,), jnp.float32)
        c_shape = jax.eval_shape(lambda z: sim.rollout_start(gm, ctrl, cfg, P(z)), z1)
        (_, _), self.cmeta = _split(c_shape)
        t_shape = jax.eval_shape(lambda z, c: sim.rollout_advance(gm, ctrl, cfg, P(z), c, self.L)[1][0], z1, c_shape)
        (_, _), self.tmeta = _split(t_shape)
        cmeta, tmeta = self.cmeta, self.tmeta

        def start(z):
            (cf, ci), _ = _split(sim.rollout_start(gm, ctrl, cfg, P(z)))
            return cf, ci

        def seg(z, cf, ci):
            c2, (traj, _, _) = sim.rollout_advance(gm, ctrl, cfg, P(z), _merge(cf, ci, cmeta), self.L)
            (c2f, c2i), _ = _split(c2)
            (tf, ti), _ = _split(traj)
            return (c2f, tf), (c2i, ti)

        def seg_vjp(z, cf, ci, dc2f, dtf):
            _, vjp, _ = jax.vjp(lambda z, cf: seg(z, cf, ci), z, cf, has_aux=True)
            return vjp((dc2f, dtf))

        def seg_jvp(z, cf, ci, dz, dcf):
            (c2f, tf), (dc2f, dtf), (c2i, ti) = jax.jvp(lambda z, cf: seg(z, cf, ci), (z, cf), (dz, dcf), has_aux=True)
            return c2f, tf, c2i, ti, dc2f, dtf

        def start_vjp(z, dcf):
            _, vjp, _ = jax.vjp(start, z, has_aux=True)
            return vjp(dcf)[0]

        def start_jvp(z, dz):
            cf, dcf, ci = jax.jvp(start, (z,), (dz,), has_aux=True)
            return cf, ci, dcf

        V = jax.vmap
        self._fns = {"start": V(start), "seg": V(seg), "seg_vjp": V(seg_vjp), "seg_jvp": V(seg_jvp),
                     "start_vjp": V(start_vjp), "start_jvp": V(start_jvp)}
        self._c = {}
        self.compile_s = {}

    def fn(self, name, *args):
        """The compiled program ``name`` (compiled on first use, its time in compile_s)."""
        if name not in self._c:
            self._c[name], self.compile_s[name] = _timed_compile(self._fns[name], *args)
        return self._c[name]

    def _cat(self, parts):
        return [jnp.concatenate([p[i] for p in parts], axis=1) for i in range(len(parts[0]))]

    def forward(self, Z, n_seg):
        """Z (B, d) -> carries [(cf, ci)] * (n_seg + 1), traj float / int leaves (B, T, ...)."""
        cf, ci = self.fn("start", Z)(Z)
        cs, tfs, tis = [(cf, ci)], [], []
        for _ in range(n_seg):
            (cf, tf), (ci, ti) = self.fn("seg", Z, cf, ci)(Z, cf, ci)
            cs.append((cf, ci)), tfs.append(tf), tis.append(ti)
        return cs, self._cat(tfs), self._cat(tis)

    def failed(self, c):
        return ~_merge(c[0], c[1], self.cmeta).ok

    def traj(self, tf, ti):
        return _merge(tf, ti, self.tmeta)


class Losses:
    """Per horizon: compiled scoring of a chained trajectory, its VJP and JVP in the
    trajectory (float leaves)."""

    def __init__(self, eng: Engine, ex_h, cell: Cell, target):
        f = score_fn(ex_h, cell, target)
        tmeta = eng.tmeta

        def both(tf, ti, failed):
            return f(_merge(tf, ti, tmeta), failed)

        def vjp(tf, ti, failed):
            ls, back = jax.vjp(lambda tf: both(tf, ti, failed)[0], tf)
            return ls, back(jnp.ones_like(ls))[0]

        def jvp(tf, ti, failed, dtf):
            return jax.jvp(lambda tf: both(tf, ti, failed)[0], (tf,), (dtf,))

        self._fns = {"loss": both, "loss_vjp": vjp, "loss_jvp": jvp}
        self._c, self.compile_s = {}, {}

    def fn(self, name, *args):
        if name not in self._c:
            self._c[name], self.compile_s[name] = _timed_compile(self._fns[name], *args)
        return self._c[name]


def chained_loss(eng: Engine, los: Losses, Z, n_seg):
    """(smooth (B,), exact (B,)) of the chained rollout of Z (B, d)."""
    cs, tf, ti = eng.forward(Z, n_seg)
    fl = eng.failed(cs[-1])
    return los.fn("loss", tf, ti, fl)(tf, ti, fl)


def chained_grad(eng: Engine, los: Losses, Z, n_seg, truncate: bool = False):
    """(smooth loss (B,), dL/dZ (B, d)) by reverse mode, segment by segment. ``truncate``:
    the carry cotangent is zeroed at every segment boundary (multiple shooting without
    continuity constraints = truncated backprop: each segment's parameter gradient only)."""
    cs, tf, ti = eng.forward(Z, n_seg)
    fl = eng.failed(cs[-1])
    ls, dtf = los.fn("loss_vjp", tf, ti, fl)(tf, ti, fl)
    L = eng.L
    dz = jnp.zeros_like(Z)
    dc = jax.tree.map(jnp.zeros_like, cs[-1][0])
    for j in reversed(range(n_seg)):
        if truncate:
            dc = jax.tree.map(jnp.zeros_like, dc)
        dtj = [x[:, j * L:(j + 1) * L] for x in dtf]
        cf, ci = cs[j]
        dzj, dc = eng.fn("seg_vjp", Z, cf, ci, dc, dtj)(Z, cf, ci, dc, dtj)
        dz = dz + dzj
    if not truncate:
        dz = dz + eng.fn("start_vjp", Z, dc)(Z, dc)
    return ls, dz


def chained_jvp(eng: Engine, los: Losses, Z, V, n_seg):
    """(smooth loss (B,), directional derivative dL/dZ . V (B,)) by forward mode."""
    cf, ci, dcf = eng.fn("start_jvp", Z, V)(Z, V)
    tfs, tis, dtfs = [], [], []
    for _ in range(n_seg):
        cf, tf, ci, ti, dcf, dtf = eng.fn("seg_jvp", Z, cf, ci, V, dcf)(Z, cf, ci, V, dcf)
        tfs.append(tf), tis.append(ti), dtfs.append(dtf)
    tf, ti, dtf = eng._cat(tfs), eng._cat(tis), eng._cat(dtfs)
    fl = eng.failed((cf, ci))
    return los.fn("loss_jvp", tf, ti, fl, dtf)(tf, ti, fl, dtf)


# -- the study of one cell ------------------------------------------------------------------
def _timed_compile(fn, *args):
    t = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    return c, time.perf_counter() - t


def _block(x):
    return jax.tree.map(lambda a: np.asarray(a), x)


def _cos(a, b):
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return float(a @ b / (na * nb)) if na > 0 and nb > 0 and np.isfinite(na) and np.isfinite(nb) else float("nan")


_ENGINES: dict = {}


def engine(cell: Cell, a, soft: bool) -> Engine:
    key = (cell.config, cell.overrides, soft)
    if key not in _ENGINES:
        _ENGINES[key] = Engine(cell, a.seg_s, a.seeds, soft)
    return _ENGINES[key]


def run_cell(cell: Cell, a) -> dict:
    t_cell = time.perf_counter()
    S, K, sigma = a.seeds, a.K, a.sigma
    eng = engine(cell, a, soft=False)
    eng_g = engine(cell, a, soft=True) if cell.soft else eng
    c0 = {k: dict(e.compile_s) for k, e in (("model", eng), ("soft", eng_g))}
    ex = experiment(cell, cell.horizon)
    n_seg = int(round(cell.horizon / a.seg_s))
    if abs(n_seg * a.seg_s - cell.horizon) > 1e-9:
        raise ValueError(f"horizon {cell.horizon} is not a multiple of the segment {a.seg_s}")
    spec = ex.spec
    lo, hi = jnp.asarray(spec.lower()), jnp.asarray(spec.upper())
    theta0 = spec.load(Path(cell.params)) if cell.params else ex.initial_theta()
    z0 = np.asarray(to_unbounded(jnp.asarray(theta0, jnp.float32), lo, hi))
    d = z0.size
    rng = np.random.default_rng(a.seed)
    zs = (z0[None] + a.jitter * rng.standard_normal((S, d))).astype(np.float32)

    target = None
    if cell.loss == "freq_amp":       # targets: 1.3 x the start's amplitude, 1.2 x its frequency
        _, tf, ti = eng.forward(jnp.asarray(np.repeat(z0[None], S, 0)), n_seg)
        q = np.asarray(eng.traj(tf, ti).joint_angle[0, int(round(min(0.5, cell.horizon / 4) / ex.sim_cfg.record_dt)):, 0])
        q = q - q.mean()
        a0 = float(np.sqrt(np.mean(q ** 2)))
        w0 = float(np.sqrt(np.mean((np.diff(q) / ex.sim_cfg.record_dt) ** 2)) / a0)
        target = jnp.asarray([1.3 * a0, 1.2 * w0], jnp.float32)

    los = Losses(eng, ex, cell, target)
    los_g = Losses(eng_g, ex, cell, target) if cell.soft else los
    if cell.exact_horizon:
        ex_x = experiment(cell, cell.exact_horizon)
        los_x = Losses(eng, ex_x, cell, target)
        n_seg_x = int(round(cell.exact_horizon / a.seg_s))
    else:
        los_x, n_seg_x = los, n_seg

    wall = {}

    def call(kind, f, *args):
        t = time.perf_counter()
        out = _block(f(*args))
        wall[kind] = wall.get(kind, 0.0) + time.perf_counter() - t
        return out

    fwd = lambda Z: chained_loss(eng, los, jnp.asarray(Z), n_seg)
    vg = lambda Z: chained_grad(eng_g, los_g, jnp.asarray(Z), n_seg)
    vg_ms = lambda Z: chained_grad(eng_g, los_g, jnp.asarray(Z), n_seg, truncate=True)
    jv = lambda Z, V: chained_jvp(eng_g, los_g, jnp.asarray(Z), jnp.asarray(V), n_seg)
    # first calls compile (timed separately); every timing below is after compile
    _block(fwd(zs)), _block(vg(zs)), _block(jv(zs, zs))
    if cell.ms:
        _block(vg_ms(zs))

    def forward_many(Zn, kind):            # (N, d), N any: padded to multiples of S
        n = Zn.shape[0]
        pad = (-n) % S
        Zp = np.concatenate([Zn, np.repeat(Zn[:1], pad, 0)]) if pad else Zn
        out = [call(kind, fwd, Zp[i:i + S]) for i in range(0, len(Zp), S)]
        return np.concatenate([o[0] for o in out])[:n], np.concatenate([o[1] for o in out])[:n]

    def exact(Zn):
        return np.asarray(_block(chained_loss(eng, los_x, jnp.asarray(Zn), n_seg_x))[1])

    _block(exact(zs))
    compile_s = {f"{k}.{n}": v for k, e in (("model", eng), ("soft", eng_g)) for n, v in e.compile_s.items()
                 if n not in c0[k] and (k == "model" or cell.soft)}
    compile_s.update({f"loss.{n}": v for n, v in los.compile_s.items()})
    if cell.soft:
        compile_s.update({f"loss_soft.{n}": v for n, v in los_g.compile_s.items()})
    if cell.exact_horizon:
        compile_s.update({f"loss_exact.{n}": v for n, v in los_x.compile_s.items()})
    log(f"  compile (new programs only) {json.dumps({k: round(v, 1) for k, v in compile_s.items()})}")

    # reference gradient: antithetic ES at z0 with many pairs, split halves for its own noise
    n_ref = a.ref_pairs
    eps = rng.standard_normal((n_ref, d)).astype(np.float32)
    lp, _ = forward_many(z0[None] + sigma * eps, "reference")
    lm, _ = forward_many(z0[None] - sigma * eps, "reference")
    contrib = ((lp - lm) / (2 * sigma))[:, None] * eps                      # (n_ref, d)
    g_ref = contrib.mean(0)
    h = n_ref // 2
    ref_half_cos = _cos(contrib[:h].mean(0), contrib[h:].mean(0))

    # estimators: (z (S, d), rng) -> (g (S, d), rollouts per seed)
    def est_fo(z, r):
        return call("fo", vg, z)[1], 1

    def est_fo_smooth(z, r):
        gs = np.stack([call("fo_smooth", vg, z + sigma * r.standard_normal(z.shape).astype(np.float32))[1]
                       for _ in range(K)])                                   # (K, S, d)
        ok = np.all(np.isfinite(gs), axis=-1, keepdims=True)
        return np.where(ok, gs, 0.0).sum(0) / np.maximum(ok.sum(0), 1), K

    def est_jvp(z, r):
        acc = np.zeros_like(z)
        for _ in range(K):
            v = r.standard_normal(z.shape).astype(np.float32)
            acc += call("jvp", jv, z, v)[1][:, None] * v
        return acc / K, K

    def est_es(z, r):
        acc = np.zeros_like(z)
        for _ in range(K // 2):
            e = r.standard_normal(z.shape).astype(np.float32)
            lp = call("es", fwd, z + sigma * e)[0]
            lm = call("es", fwd, z - sigma * e)[0]
            acc += ((lp - lm) / (2 * sigma))[:, None] * e
        return acc / (K // 2), 2 * (K // 2)

    def est_ms(z, r):
        return call("fo_ms", vg_ms, z)[1], 1

    def est_random(z, r):
        return r.standard_normal(z.shape).astype(np.float32), 0

    ests = {"fo": est_fo, "fo_smooth": est_fo_smooth, "jvp": est_jvp, "es": est_es}
    if cell.ms:
        ests["fo_ms"] = est_ms
    ests["random"] = est_random

    ex0 = exact(zs)
    tx = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(a.lr))
    upd = jax.jit(jax.vmap(lambda g, o, z: tx.update(g, o, z)))
    out = {"name": cell.name, "config": cell.config, "horizon_s": cell.horizon,
           "exact_horizon_s": cell.exact_horizon or cell.horizon, "soft_contact": cell.soft,
           "soft_solref": list(SOFT_SOLREF) if cell.soft else None,
           "ms_segments": n_seg if cell.ms else 0, "segment_s": a.seg_s, "loss": cell.loss, "n_free": int(d),
           "seeds": S, "K": K,
           "sigma_z": sigma, "lr": a.lr, "steps": a.steps, "jitter_z": a.jitter,
           "ref_pairs": n_ref, "ref_half_cos": ref_half_cos, "ref_norm": float(np.linalg.norm(g_ref)),
           "g_ref": g_ref.tolist(), "compile_s": compile_s, "exact_start": ex0.tolist(),
           "estimators": {}}
    if target is not None:
        out["freq_amp_target"] = np.asarray(target).tolist()

    for i_est, (name, est) in enumerate(ests.items()):
        r = np.random.default_rng([a.seed, 1 + i_est])
        z = zs.copy()
        opt = jax.vmap(tx.init)(jnp.asarray(z))
        w0 = dict(wall)
        g0 = None
        rollouts = 0
        nonfinite = 0
        for step in range(a.steps):
            g, n = est(z, r)
            rollouts += n
            fin = np.all(np.isfinite(g), axis=-1)
            nonfinite += int(np.sum(~fin))
            g = np.where(fin[:, None], g, 0.0).astype(np.float32)
            if step == 0:
                g0 = g.copy()
                nf0 = int(np.sum(~fin))
            u, opt = upd(jnp.asarray(g), opt, jnp.asarray(z))
            z = np.asarray(optax.apply_updates(jnp.asarray(z), u))
        est_wall = sum(wall.get(k, 0.0) - w0.get(k, 0.0) for k in wall)
        e = out["estimators"][name] = _summarise(g0, g_ref, ex0, exact(z), rollouts, est_wall, S, cell,
                                                 nonfinite_first=nf0, nonfinite_all=nonfinite)
        log(f"  {name:10s} cos {e['cos_mean']:+.3f} ± {e['cos_std']:.3f}  rel.sd {e['rel_std']:.2f}"
            f"  gain {e['gain_mean']:+.4f} ± {e['gain_std']:.4f}  wall {est_wall:.1f} s")

    # CMA-ES continuation, population K, `steps` generations, sigma in z (evosax, vmapped over seeds)
    from evosax.algorithms import CMA_ES
    es = CMA_ES(population_size=K, solution=jnp.zeros((d,), jnp.float32))
    params = es.default_params.replace(std_init=jnp.asarray(sigma, jnp.float32))
    keys = jax.random.split(jax.random.PRNGKey(a.seed), S)
    st = jax.vmap(lambda k, m: es.init(k, m, params))(keys, jnp.asarray(zs))
    ask = jax.jit(jax.vmap(lambda k, s: es.ask(k, s, params)))
    tell = jax.jit(jax.vmap(lambda k, x, f, s: es.tell(k, x, f, s, params)))
    w0 = dict(wall)
    for gen in range(a.steps):
        keys = jax.vmap(lambda k: jax.random.fold_in(k, gen))(keys)
        x, st = ask(keys, st)                                              # (S, K, d)
        _, fe = forward_many(np.asarray(x).reshape(S * K, d), "cma")       # CMA sees the exact loss
        st, _ = tell(keys, x, jnp.asarray(fe.reshape(S, K), jnp.float32), st)
    cma_wall = sum(wall.get(k, 0.0) - w0.get(k, 0.0) for k in wall)
    out["estimators"]["cma"] = e = _summarise(None, g_ref, ex0, exact(np.asarray(st.mean)), K * a.steps,
                                              cma_wall, S, cell)
    log(f"  cma        gain {e['gain_mean']:+.4f} ± {e['gain_std']:.4f}  wall {cma_wall:.1f} s")
    out["wall_s_by_kind"] = dict(wall)
    out["cell_wall_s"] = time.perf_counter() - t_cell
    return out


def _summarise(g0, g_ref, ex0, ex1, rollouts, wall_s, S, cell, nonfinite_first=0, nonfinite_all=0):
    """Per-estimator numbers: per-seed lists plus mean / std across seeds."""
    gain = (np.asarray(ex0, np.float64) - np.asarray(ex1, np.float64))
    g0 = None if g0 is None else np.asarray(g0, np.float64)                # float32 norms overflow               # > 0: the exact loss fell
    sim_s = rollouts * cell.horizon                                        # per seed
    wall_seed = wall_s / S
    r = {"rollouts_per_seed": rollouts, "sim_s_per_seed": sim_s, "wall_s_all_seeds": wall_s,
         "exact_end": np.asarray(ex1).tolist(), "gain": gain.tolist(),
         "gain_mean": float(np.mean(gain)), "gain_std": float(np.std(gain, ddof=1)) if S > 1 else 0.0,
         "gain_per_sim_s": float(np.mean(gain) / sim_s) if sim_s > 0 else None,
         "gain_per_wall_s": float(np.mean(gain) / wall_seed) if wall_seed > 0 else None}
    if g0 is not None:
        cos = np.array([_cos(g, g_ref) for g in g0])
        norms = np.linalg.norm(g0, axis=1)
        gm = g0.mean(0)
        rel = float(np.sqrt(np.mean(np.sum((g0 - gm) ** 2, 1))) / np.linalg.norm(gm)) if np.linalg.norm(gm) > 0 else float("nan")
        r.update({"cos": cos.tolist(), "cos_mean": float(np.nanmean(cos)),
                  "cos_std": float(np.nanstd(cos, ddof=1)) if S > 1 else 0.0,
                  "grad_norm": norms.tolist(), "rel_std": rel,
                  "nonfinite_first": nonfinite_first, "nonfinite_all_steps": nonfinite_all,
                  "g_first": np.round(g0, 6).tolist()})
    return r


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="JSON file to write (rewritten after each cell)")
    ap.add_argument("--cells", default="", help="comma-separated cell names (default: all; see all_cells)")
    ap.add_argument("--max-horizon", type=float, default=None, help="skip cells whose horizons exceed this [s]")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--K", type=int, default=4, help="rollouts per estimate (fo_smooth, jvp, es, CMA population)")
    ap.add_argument("--steps", type=int, default=4, help="Adam steps / CMA generations of the budget")
    ap.add_argument("--sigma", type=float, default=0.05, help="perturbation / smoothing scale in z")
    ap.add_argument("--lr", type=float, default=0.02, help="Adam step in z (the sweep's refine_lr default)")
    ap.add_argument("--ref-pairs", type=int, default=100, help="antithetic pairs of the reference ES gradient")
    ap.add_argument("--jitter", type=float, default=1e-3, help="per-seed start jitter in z")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seg-s", type=float, default=0.5, help="segment of the chained rollout [s]; horizons are multiples")
    ap.add_argument("--device-label", default=None, help="device name for the JSON (default: jax's)")
    ap.add_argument("--smoke", action="store_true", help="tiny cells and budgets (CI / CPU check of the GPU script)")
    a = ap.parse_args(argv)
    if a.smoke:
        a.K, a.steps, a.ref_pairs = 2, 1, 4      # seeds and segment as given: programs shared with a study
    cells = smoke_cells() if a.smoke else all_cells()
    if a.cells:
        want = a.cells.split(",")
        unknown = set(want) - {c.name for c in cells}
        if unknown:
            sys.exit(f"error: unknown cells {sorted(unknown)}; known: {[c.name for c in cells]}")
        cells = [c for c in cells if c.name in want]
    if a.max_horizon is not None:
        cells = [c for c in cells if max(c.horizon, c.exact_horizon or 0) <= a.max_horizon]
    dev = jax.devices()[0]
    res = {"device": a.device_label or f"{dev.platform}: {dev.device_kind}", "jax": jax.__version__,
           "cpu_count": os.cpu_count(), "host": platform.processor() or platform.machine(),
           "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(a).items()},
           "cells": [], "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    cache = os.environ.get("GRADIENT_STUDY_CACHE", str(a.out.with_suffix(".jax_cache")))
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    res["compilation_cache"] = cache
    if a.out.is_file():                                    # continue: keep finished cells
        old = json.loads(a.out.read_text())
        res["cells"] = [c for c in old.get("cells", []) if c["name"] in {x.name for x in cells}]
    done = {c["name"] for c in res["cells"]}
    for cell in cells:
        if cell.name in done:
            log(f"[gradient_study] {cell.name}: already in {a.out}, skipped")
            continue
        log(f"[gradient_study] {cell.name} (seeds {a.seeds}, K {a.K}, steps {a.steps})")
        try:
            res["cells"].append(run_cell(cell, a))
        except Exception as e:                             # one broken cell never loses the others
            log(f"  FAILED: {type(e).__name__}: {e}")
            res["cells"].append({"name": cell.name, "error": f"{type(e).__name__}: {e}"})
        res["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        a.out.write_text(json.dumps(res, indent=1, allow_nan=True))
    log(f"[gradient_study] wrote {a.out}")


if __name__ == "__main__":
    main()
