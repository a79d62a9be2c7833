"""Optimiser core on toy objectives: bounded CMA-ES (evosax), failures, restarts, resume, refine."""
import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxgait.search.bounds import to_bounded, to_unbounded
from mjxgait.search.callbacks import Callback
from mjxgait.search.checkpoint import HISTORY_COLUMNS
from mjxgait.search.cmaes import CMAConfig, init_state, make_generation
from mjxgait.search.driver import run_cmaes
from mjxgait.search.refine import refine
from mjxgait.core.params import Param, ParamSpec


def box_spec(n, default=2.0, lo=-3.0, hi=5.0):
    return ParamSpec(tuple(Param(f"g.x{i}", default, lo, hi) for i in range(n)))


def sphere(theta):                       # max 0 at theta = 1
    return -jnp.sum((theta - 1.0) ** 2, axis=-1)


def rosenbrock(theta):                   # max 0 at theta = 1
    x = theta
    return -jnp.sum(100.0 * (x[..., 1:] - x[..., :-1] ** 2) ** 2 + (1.0 - x[..., :-1]) ** 2, axis=-1)


@pytest.fixture(scope="module")
def spec6():
    return box_spec(6)


def finite_tree(es):
    """The CMA distribution (mean, step size, paths, covariance) is finite. evosax's own
    archive (best_solution / best_fitness) starts as NaN / inf and is not used by us."""
    core = [getattr(es, f) for f in ("mean", "std", "p_std", "p_c", "C", "D", "B") if hasattr(es, f)]
    return len(core) >= 6 and all(bool(jnp.all(jnp.isfinite(x))) for x in core)


# -- transform ------------------------------------------------------------------------------
def test_transform_bounds_and_roundtrip():
    lo = np.array([-3.0, 0.0, 0.1, 2.0], np.float32)
    hi = np.array([5.0, 1e-3, 0.3, 2.0], np.float32)       # last one degenerate
    z = jnp.array(np.random.default_rng(0).normal(0, 30, (4000, 4)), jnp.float32)
    z = z.at[0].set(1e4).at[1].set(-1e4)
    th = to_bounded(z, lo, hi)
    assert bool(jnp.all(th >= lo)) and bool(jnp.all(th <= hi))
    assert np.allclose(np.asarray(th[0, :3]), hi[:3]) and np.allclose(np.asarray(th[1, :3]), lo[:3])
    theta = jnp.array([[1.3, 4e-4, 0.2, 2.0], [-2.9, 1e-5, 0.29, 2.0]], jnp.float32)
    back = to_bounded(to_unbounded(theta, lo, hi), lo, hi)
    assert np.allclose(np.asarray(back), np.asarray(theta), rtol=1e-5, atol=1e-6 * (hi - lo + 1))
    assert bool(jnp.all(jnp.isfinite(to_unbounded(jnp.asarray(lo), lo, hi))))


def test_config_validation():
    with pytest.raises(ValueError, match="strategy"):
        CMAConfig(strategy="adam")
    with pytest.raises(ValueError, match="population"):
        CMAConfig(population=2)


# -- CMA-ES ---------------------------------------------------------------------------------
def test_cma_improves_sphere_and_rosenbrock(spec6):
    f0 = float(sphere(jnp.asarray(spec6.defaults())))                     # -6
    r = run_cmaes(sphere, spec6, CMAConfig(sigma_init=0.2, population=16, generations=40, seed=3), progress=False)
    assert r.best_fitness > 1e-3 * f0, (r.best_fitness, f0)
    assert np.allclose(r.best_theta, 1.0, atol=0.05)
    assert r.history.shape == (40, len(HISTORY_COLUMNS)) and r.history[-1, 6] == r.best_fitness
    spec = box_spec(4, default=-1.0, lo=-2.0, hi=2.0)
    f0 = float(rosenbrock(jnp.asarray(spec.defaults())))                   # -1212
    r = run_cmaes(rosenbrock, spec, CMAConfig(sigma_init=0.2, population=16, generations=120, seed=0), progress=False)
    assert r.best_fitness > -0.5 and r.best_fitness > 1e-3 * f0, r.best_fitness


def test_sep_cma_improves_sphere():
    spec = box_spec(10)
    r = run_cmaes(sphere, spec, CMAConfig(sigma_init=0.2, population=12, generations=50, strategy="sep_cma"),
                  progress=False)
    assert r.best_fitness > -0.01, r.best_fitness
    assert "C" in type(r.state.es).__dataclass_fields__ and r.state.es.C.shape == (10,)   # diagonal


@pytest.mark.parametrize("bounds, sigma, gens, atol", [("sigmoid", 3.0, 30, 1e-2), ("reflect", 0.3, 60, 5e-2)])
def test_bounds_never_violated(spec6, bounds, sigma, gens, atol):
    lo, hi = spec6.lower(), spec6.upper()

    def push_out(theta):                  # optimum far outside the box; flag any violation as failed
        out = jnp.any(theta < lo, -1) | jnp.any(theta > hi, -1)
        return jnp.sum(theta * jnp.array([-50.0, 50, -50, 50, -50, 50]), -1), out

    cfg = CMAConfig(population=16, generations=gens, sigma_init=sigma, bounds=bounds)
    gen = make_generation(push_out, spec6, cfg)
    state, key = init_state(spec6, cfg), jax.random.PRNGKey(0)
    for _ in range(gens):
        key, k = jax.random.split(key)
        state, st = gen(state, k)
        assert int(st.n_failed) == 0
        assert np.all(np.asarray(st.center) >= lo) and np.all(np.asarray(st.center) <= hi)
    bt = np.asarray(state.best_theta)
    assert np.all(bt >= lo) and np.all(bt <= hi)
    assert np.allclose(bt, [-3, 5, -3, 5, -3, 5], atol=atol)        # it does reach the bounds


def test_nan_half_population_keeps_state_finite(spec6):
    cfg = CMAConfig(sigma_init=0.2, population=16, generations=25, seed=1)
    pop = cfg.population

    def half_nan(theta):                  # every other candidate "blows up"
        f = sphere(theta)
        return jnp.where(jnp.arange(pop) % 2 == 0, jnp.nan, f)

    gen = make_generation(half_nan, spec6, cfg)
    state, key = init_state(spec6, cfg), jax.random.PRNGKey(1)
    f0 = float(sphere(jnp.asarray(spec6.defaults())))
    for _ in range(cfg.generations):
        key, k = jax.random.split(key)
        state, st = gen(state, k)
        assert int(st.n_failed) == pop // 2
        assert np.isfinite(float(st.best)) and np.isfinite(float(st.mean))
        assert finite_tree(state.es) and np.isfinite(float(st.sigma))
    assert float(state.best_fitness) > 0.05 * f0          # still optimises on the survivors


def test_failed_mask_and_all_failed(spec6):
    cfg = CMAConfig(sigma_init=0.2, population=8)

    def liar(theta):                      # failed candidates claim a huge (or +inf) fitness
        f = sphere(theta)
        failed = theta[:, 0] > 2.0
        return jnp.where(failed, jnp.where(theta[:, 1] > 2.0, jnp.inf, 1e9), f), failed

    gen = make_generation(liar, spec6, cfg)
    state, key = init_state(spec6, cfg), jax.random.PRNGKey(2)
    n_failed = []
    for _ in range(5):
        key, k = jax.random.split(key)
        state, st = gen(state, k)
        assert float(st.best_fitness) <= 0.0 and float(st.best) <= 0.0
        n_failed.append(int(st.n_failed))
    assert sum(n_failed) > 0
    assert float(st.center[0]) < 1.9          # the search moves toward the true optimum (1), not the liars

    dead = make_generation(lambda th: jnp.full(th.shape[:1], jnp.nan), spec6, cfg)
    s0 = init_state(spec6, cfg)
    s1, st = dead(s0, jax.random.PRNGKey(3))
    assert int(st.n_failed) == 8 and float(st.best) == -np.inf and np.isnan(float(st.mean))
    assert finite_tree(s1.es)
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(jax.tree.leaves(s0.es), jax.tree.leaves(s1.es)))


def test_generation_traced_once(spec6, tmp_path):
    traces = []

    def counted(theta):
        traces.append(theta.shape)            # runs only while tracing
        return sphere(theta)

    run_cmaes(counted, spec6, CMAConfig(sigma_init=0.2, population=8, generations=15), progress=False,
              out_dir=tmp_path, checkpoint_every=4)
    assert len(traces) == 1
    traces.clear()                            # IPOP: one trace per population size, no more
    r = run_cmaes(counted, spec6, CMAConfig(sigma_init=0.2, population=8, generations=15, restarts=2, tol_fun=1e9,
                                            stall_generations=3), progress=False)
    assert r.restarts == 2 and r.population == 32
    assert sorted(s[0] for s in traces) == [8, 16, 32]


def test_last_population_and_terms(spec6, tmp_path):
    def with_terms(theta):                    # (fitness, failed, terms); x0 > 2.5 fails
        d = jnp.sum((theta - 1.0) ** 2, axis=-1)
        return -d, theta[:, 0] > 2.5, {"dist2": d, "x0": theta[:, 0]}

    r = run_cmaes(with_terms, spec6, CMAConfig(population=8, generations=3, sigma_init=0.3), out_dir=tmp_path,
                  progress=False)
    p = np.load(tmp_path / "population.npz")
    assert p["theta"].shape == (8, 6) and p["theta"].dtype == np.float32 and int(p["generation"]) == 3
    assert list(p["names"]) == list(spec6.free_names)
    np.testing.assert_allclose(p["term.x0"], p["theta"][:, 0])
    np.testing.assert_allclose(p["fitness"], -p["term.dist2"], rtol=1e-6)
    np.testing.assert_array_equal(p["failed"], p["theta"][:, 0] > 2.5)
    assert np.array_equal(r.last_population["fitness"], p["fitness"])


def test_chunked_matches_unchunked(spec6):
    cfg = CMAConfig(sigma_init=0.2, population=16)
    s0, k = init_state(spec6, cfg), jax.random.PRNGKey(4)
    _, a = make_generation(sphere, spec6, cfg)(s0, k)
    _, b = make_generation(sphere, spec6, CMAConfig(sigma_init=0.2, population=16, chunk=5))(s0, k)   # padded blocks
    _, c = make_generation(lambda t: sphere(t), spec6, CMAConfig(sigma_init=0.2, population=16, chunk=4),
                           per_candidate=True)(s0, k)
    for x in (b, c):
        assert np.allclose(np.asarray(x.best_theta), np.asarray(a.best_theta), atol=1e-6)
        assert np.isclose(float(x.mean), float(a.mean), rtol=1e-5)


# The CMA trajectory of a fixed seed, recorded per CPU (conftest.cpu_id) under the locked
# versions at XLA's default optimisation level: best fitness, best theta and final CMA mean
# (z) / step size, as float.hex of the float32 values, and the final population. First
# recorded before the optimize.py split (commit 6b4c9e1) on CI's CPU; recorded again
# 2026-12-24 on the CPU below, whose bits differ from those in the last places with that
# commit's code too. On a CPU with no recording the test skips, and
# test_driver_is_evosax_by_hand checks the same trajectory within one run.
PRE_SPLIT_KW = {
    "plain": dict(sigma_init=0.2, population=8, generations=6, seed=7),
    "ipop": dict(sigma_init=0.2, population=8, generations=9, seed=7, restarts=2, tol_fun=1e9, stall_generations=2),
}
PRE_SPLIT = {
    "AuthenticAMD AMD EPYC family 25 model 1 65d684e5": {
        "plain": ("-0x1.5f42280000000p+9",
                  ["0x1.c590f80000000p-1", "0x1.0c8ff80000000p-1", "-0x1.1a54800000000p-3", "-0x1.040e300000000p-1",
                   "0x1.a562c00000000p+0", "0x1.35c66e0000000p+2"],
                  ["0x1.ca989e0000000p-2", "0x1.ae76520000000p-2", "0x1.206ed60000000p-1", "0x1.db7af20000000p-2",
                   "0x1.41ae840000000p-1", "0x1.0839440000000p+0"], "0x1.6393fe0000000p-3", 8),
        "ipop": ("-0x1.15fb0c0000000p+7",
                 ["0x1.c102880000000p-1", "0x1.5c31b00000000p+0", "0x1.364d580000000p+0", "0x1.31b0700000000p+0",
                  "0x1.eca0000000000p+0", "0x1.9405500000000p+1"],
                 ["0x1.c788b00000000p-2", "0x1.9eaa4a0000000p-2", "0x1.c91f020000000p-2", "0x1.ca8ea80000000p-2",
                  "0x1.0a795a0000000p-1", "0x1.a542120000000p-1"], "0x1.dc892c0000000p-3", 32)},
}


def _locked() -> bool:
    """The installed jax, jaxlib, evosax, flax and numpy are the lock's."""
    from conftest import locked
    return locked(("jax", "jaxlib", "evosax", "flax", "numpy"))


@pytest.mark.parametrize("case", sorted(PRE_SPLIT_KW))
def test_trajectory_bit_identical_to_pre_split(spec6, case, request):
    """The CMA trajectory of a fixed seed did not move in the split of optimize.py into
    cmaes/checkpoint/callbacks/driver (bit for bit; float32 on the CPU backend, XLA's default
    optimisation level), under the locked versions (``bash .ci/run --latest`` installs
    others: skipped there)."""
    if jax.default_backend() != "cpu" or not _locked():
        pytest.skip("values recorded on the CPU backend under constraints.txt")
    from conftest import recorded_here, rerun_at_default_xla
    best, theta, mean, std, pop = recorded_here(PRE_SPLIT)[case]
    if rerun_at_default_xla(request):
        return
    r = run_cmaes(rosenbrock, spec6, CMAConfig(**PRE_SPLIT_KW[case]), progress=False)
    hexes = lambda a: [float(x).hex() for x in np.asarray(a, np.float32)]  # noqa: E731
    assert float(r.best_fitness).hex() == best and hexes(r.best_theta) == theta
    assert hexes(r.state.es.mean) == mean and float(r.state.es.std).hex() == std and r.population == pop


def test_driver_is_evosax_by_hand(spec6):
    """Within one run, on any CPU: run_cmaes is evosax's CMA-ES with the driver's key
    schedule (``key, sub = split(key)``, then ``k_ask, k_tell = split(sub)``), the box map and
    the fitness sign, written out by hand. To float32 rounding, not bit for bit: the driver
    fuses ask, fitness and tell into one XLA program with its failure masks, which XLA may
    schedule differently at its default level (seen: the step size's last bit)."""
    from mjxgait.search.bounds import _box_maps
    from mjxgait.search.cmaes import strategy
    cfg = CMAConfig(**PRE_SPLIT_KW["plain"])
    es, params = strategy(cfg, spec6.n_free, cfg.population)
    box, _ = _box_maps(cfg.bounds, jnp.asarray(spec6.lower()), jnp.asarray(spec6.upper()))

    @jax.jit
    def gen(st, key):
        k_ask, k_tell = jax.random.split(key)
        z, st = es.ask(k_ask, st, params)
        f = rosenbrock(box(z))
        st, _ = es.tell(k_tell, z, -f, st, params)
        return st, jnp.max(f)

    st, key, best = init_state(spec6, cfg).es, jax.random.PRNGKey(cfg.seed), -np.inf
    for _ in range(cfg.generations):
        key, sub = jax.random.split(key)
        st, b = gen(st, sub)
        best = max(best, float(b))
    r = run_cmaes(rosenbrock, spec6, cfg, progress=False)
    np.testing.assert_allclose(np.asarray(r.state.es.mean), np.asarray(st.mean), rtol=1e-5, atol=1e-6)
    assert float(r.state.es.std) == pytest.approx(float(st.std), rel=1e-5)
    assert r.best_fitness == pytest.approx(best, rel=1e-5)


def test_callbacks_order_and_stop(spec6):
    """The driver reports to callbacks in order (start, compile before/after, generations, end,
    close) and a callback returning True stops the run normally."""
    events = []

    class Recorder(Callback):
        def on_start(self, start):
            events.append(("start", start.meta["generation"], start.resumed))

        def on_compile(self, event):
            events.append(("compile", event.population, event.seconds is not None))

        def on_generation(self, info):
            events.append(("gen", info.generation, len(info.history), info.done))
            return info.generation == 2

        def on_end(self, result):
            events.append(("end", result.stop_reason, result.generations))

        def close(self):
            events.append(("close",))

    r = run_cmaes(sphere, spec6, CMAConfig(sigma_init=0.2, population=8, generations=5), callbacks=[Recorder()],
                  progress=False)
    assert r.stop_reason == "callback" and r.generations == 2
    assert events == [("start", 0, False), ("compile", 8, False), ("compile", 8, True), ("gen", 1, 1, False),
                      ("gen", 2, 2, False), ("end", "callback", 2), ("close",)]


class Killed(Exception):
    pass


@pytest.mark.parametrize("restart", [False, True])
def test_resume_is_bit_identical(spec6, tmp_path, restart):
    kw = dict(restarts=1, tol_fun=1e9, stall_generations=2) if restart else {}
    cfg = CMAConfig(sigma_init=0.2, population=8, generations=6, seed=7, **kw)
    full = run_cmaes(rosenbrock, spec6, cfg, out_dir=tmp_path / "a", checkpoint_every=3, progress=False)

    class Kill(Callback):
        def on_generation(self, info):
            if info.generation == 5:
                raise Killed

    with pytest.raises(Killed):
        run_cmaes(rosenbrock, spec6, cfg, out_dir=tmp_path / "b", checkpoint_every=3, callbacks=[Kill()],
                  progress=False)
    res = run_cmaes(rosenbrock, spec6, cfg, out_dir=tmp_path / "b", checkpoint_every=3, resume=True,
                    progress=False)
    assert res.generations == full.generations == 6
    assert np.array_equal(res.best_theta, full.best_theta) and res.best_fitness == full.best_fitness
    assert all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(res.state), jax.tree.leaves(full.state)))
    cols = [0, 1, 2, 3, 4, 6, 7, 8]           # everything but wall_s
    assert np.array_equal(res.history[:, cols], full.history[:, cols])
    if restart:
        assert res.restarts == 1 and res.population == 16
    rows = list(csv.reader(open(tmp_path / "b" / "history.csv")))
    assert rows[0][:6] == ["generation", "best", "mean", "n_failed", "sigma", "wall_s"]
    assert [int(r[0]) for r in rows[1:]] == [1, 2, 3, 4, 5, 6]
    assert (tmp_path / "b" / "best_params.json").is_file()
    pa, pb = np.load(tmp_path / "a" / "population.npz"), np.load(tmp_path / "b" / "population.npz")
    assert sorted(pa.files) == sorted(pb.files) and all(np.array_equal(pa[k], pb[k]) for k in pa.files)
    assert pa["theta"].shape == (full.population, 6) and int(pa["generation"]) == 6
    # resuming a finished run evaluates nothing; its last generation comes from the checkpoint
    again = run_cmaes(rosenbrock, spec6, cfg, out_dir=tmp_path / "b", resume=True, progress=False)
    assert np.array_equal(again.last_population["theta"], pa["theta"])
    # continuing a finished run to more generations works; a different config is refused
    more = run_cmaes(rosenbrock, spec6, CMAConfig(sigma_init=0.2, population=8, generations=8, seed=7, **kw),
                     out_dir=tmp_path / "b", resume=True, progress=False)
    assert more.generations == 8 and more.best_fitness >= full.best_fitness
    with pytest.raises(ValueError, match="another config"):
        run_cmaes(rosenbrock, spec6, CMAConfig(sigma_init=0.2, population=8, generations=8, seed=8, **kw),
                  out_dir=tmp_path / "b", resume=True, progress=False)
    with pytest.raises(FileNotFoundError):
        run_cmaes(rosenbrock, spec6, cfg, out_dir=tmp_path / "none", resume=True, progress=False)


# -- refinement -----------------------------------------------------------------------------
def test_refine_improves_smooth_toy():
    spec = box_spec(4, default=-1.0, lo=-2.0, hi=2.0)
    theta0 = np.array([0.5, 0.1, -0.3, 0.8], np.float32)
    f = lambda t: rosenbrock(t)
    r = refine(f, theta0, spec, steps=300, lr=0.05, clip_norm=10.0, exact_fn=jax.vmap(f))
    assert r.improved and r.value > r.value0 + 0.9 * abs(r.value0), (r.value0, r.value)
    assert r.values.shape == (300,) and np.all(np.isfinite(r.grad_norms)) and not r.skipped.any()
    assert np.all(r.theta >= spec.lower()) and np.all(r.theta <= spec.upper())
    # smoothing with perturbations still ascends
    rp = refine(f, theta0, spec, steps=100, lr=0.05, clip_norm=10.0, n_perturb=8, perturb_scale=0.02,
                key=jax.random.PRNGKey(0))
    assert rp.improved and rp.value > rp.value0


def test_refine_rejects_non_improving_and_skips_nan():
    spec = box_spec(3, default=0.0, lo=-2.0, hi=2.0)
    theta0 = np.zeros(3, np.float32)
    smooth = lambda t: -jnp.sum((t - 1.0) ** 2)                 # surrogate says "go to 1"
    exact = lambda th: -jnp.sum(th ** 2, -1)                      # truth says 0 is optimal
    r = refine(smooth, theta0, spec, steps=50, lr=0.1, clip_norm=1.0, exact_fn=exact)
    assert r.values[-1] > r.values[0]                             # the surrogate did improve ...
    assert not r.improved and r.best_step == -1 and np.array_equal(r.theta, theta0)   # ... rejected
    assert r.value == r.value0 == 0.0 and np.all(r.eval_values < 0)
    # loss descent convention
    rl = refine(lambda t: jnp.sum((t - 1.0) ** 2), theta0, spec, steps=100, lr=0.1, clip_norm=1.0,
                maximize=False)
    assert rl.improved and rl.value < 0.1 * rl.value0
    # non-finite gradients: every step skipped, nothing moves, no exception
    rn = refine(lambda t: jnp.sqrt(-1.0 - jnp.sum(t ** 2)), theta0, spec, steps=5, lr=0.1, clip_norm=1.0)
    assert rn.skipped.all() and not rn.improved and np.array_equal(rn.theta_final, theta0)


def test_interrupt_in_the_first_generation_resumes(spec6, tmp_path):
    """Generation 0 (initial state and key) is checkpointed before the first compile, so a
    Ctrl-C inside generation 1 (here: while it is traced) leaves a resumable run that then
    equals an uninterrupted one."""
    cfg = CMAConfig(sigma_init=0.2, population=8, generations=4, seed=11)
    full = run_cmaes(sphere, spec6, cfg, out_dir=tmp_path / "a", checkpoint_every=3, progress=False)

    def ctrl_c(theta):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_cmaes(ctrl_c, spec6, cfg, out_dir=tmp_path / "b", checkpoint_every=3, progress=False)
    assert (tmp_path / "b" / "checkpoint.npz").is_file()
    res = run_cmaes(sphere, spec6, cfg, out_dir=tmp_path / "b", checkpoint_every=3, resume=True, progress=False)
    assert res.generations == 4 and np.array_equal(res.best_theta, full.best_theta)
    cols = [0, 1, 2, 3, 4, 6, 7, 8]
    assert np.array_equal(res.history[:, cols], full.history[:, cols])


def test_max_wall_s_ends_the_run_normally(spec6, tmp_path):
    r = run_cmaes(sphere, spec6, CMAConfig(sigma_init=0.2, population=16, generations=50, seed=3, max_wall_s=1e-9),
                  out_dir=tmp_path, progress=False)
    assert r.stop_reason == "wall_time" and r.generations == 1
    assert (tmp_path / "best_params.json").is_file() and (tmp_path / "checkpoint.npz").is_file()
    assert CMAConfig(max_wall_s=5.0).fingerprint() == CMAConfig().fingerprint()   # resumable with another limit


def test_recorded_bits_of_another_cpu_skip_saying_why():
    from conftest import cpu_id, recorded_here
    assert recorded_here({cpu_id(): 3}) == 3
    with pytest.raises(pytest.skip.Exception, match="XLA's CPU code differs between CPUs"):
        recorded_here({"GenuineIntel Some Xeon family 6 model 85 0000abcd": 3})
