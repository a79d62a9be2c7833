"""The controller protocol, the architecture registry and reading parameters by name
(issue 15 items 1, 2; issue 25 item 1): every registered architecture builds a Controller,
through ``mjxgait.make_controller`` too; reordering a spec (and its vector alike) changes no
output; the registry is the one list of architectures."""
import dataclasses
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxgait
from mjxgait.body.model import body_facts
from mjxgait.core.controller import Controller
from mjxgait.core.errors import ConfigError
from mjxgait.core.params import Param, ParamSpec
from mjxgait.core.types import N_MUSCLES, Sensors
from mjxgait.scenario import config as C
from mjxgait.spinal import registry
from mjxgait.spinal.controller import ControllerBase
from mjxgait.spinal.hybrid import HybridController
from mjxgait.spinal.neurons import eq51_frequency

ROOT = Path(__file__).resolve().parents[1]
BODY = body_facts("gait2d")


def build(arch):
    return registry.make(arch, {}, dt=0.005, body=BODY)


def random_sensors(seed: int) -> Sensors:
    r = np.random.default_rng(seed)
    u = lambda lo, hi, n=None: jnp.asarray(r.uniform(lo, hi, n), jnp.float32)  # noqa: E731
    return Sensors(muscle_length=u(0.5, 1.3, 18), muscle_velocity=u(-1.0, 1.0, 18),
                   muscle_force=u(0.0, 1.0, 18), grf_heel=u(0.0, 0.8, 2), grf_toe=u(0.0, 0.8, 2),
                   trunk_angle=u(-0.2, 0.3), trunk_angvel=u(-1.0, 1.0), joint_angle=u(-0.6, 0.6, 6),
                   joint_vel=u(-3.0, 3.0, 6), pelvis_pos=jnp.array([0.1, 0.9]), pelvis_vel=u(0.5, 1.5, 2))


def random_params(spec: ParamSpec, seed: int) -> jnp.ndarray:
    """A full vector away from the defaults (uniform within each parameter's bounds)."""
    r = np.random.default_rng(seed)
    return jnp.asarray(r.uniform(spec.lower(False), spec.upper(False)), jnp.float32)


def permuted(ctrl, perm_of):
    """The same controller with its spec(s) reordered by ``perm_of(spec) -> spec``."""
    if isinstance(ctrl, HybridController):
        return HybridController(permuted(ctrl.cpg, perm_of), permuted(ctrl.reflex, perm_of),
                                merge=ctrl.merge, gate=ctrl.gate, mlr_gate=ctrl.mlr_gate)
    return dataclasses.replace(ctrl, spec=perm_of(ctrl.spec))


def run(ctrl, p, n_steps: int = 4):
    """init + n_steps ticks on random sensors -> (final state, stacked u, stacked aux)."""
    def f(p):
        s = ctrl.init(p)
        us, auxs = [], []
        for k in range(n_steps):
            s, u, aux = ctrl.step(p, s, random_sensors(k), jnp.float32(k * ctrl.dt))
            us.append(u)
            auxs.append(aux)
        return s, jnp.stack(us), jax.tree_util.tree_map(lambda *a: jnp.stack(a), *auxs)
    return jax.jit(f)(p)


def test_registry_is_the_one_list():
    # config validation reads the registry's keys from its source (no jax import): equal to
    # the imported registry, in order
    assert C.CHOICES["controller.arch"] == C._arch_names() == registry.ARCH_NAMES == tuple(registry.REGISTRY)
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- registry:begin[^>]*-->\n(.*?)\n<!-- registry:end -->", readme, re.S)
    assert m and m.group(1) == registry.markdown_table(), "README table != registry.markdown_table()"
    with pytest.raises(ConfigError, match="unknown controller.arch"):
        registry.make("cpg9")


@pytest.mark.parametrize("arch", registry.ARCH_NAMES)
def test_make_controller_builds_every_registered_architecture(arch):
    """``mjxgait.make_controller`` is :func:`registry.make`: every name, with the model's body
    facts; the ones that read the body weight or leg geometry refuse to guess without them."""
    assert mjxgait.make_controller is registry.make
    c = mjxgait.make_controller(arch, dt=0.005, body=BODY)
    assert isinstance(c, Controller) and c.dt == 0.005 and c.spec.n_all > 0
    needs = arch in ("phase4", "reflex", "reflex_gait", "muscle8_reflex", "scone_gait")
    if needs:
        with pytest.raises(ConfigError, match="body facts"):
            mjxgait.make_controller(arch)
    else:
        assert mjxgait.make_controller(arch).spec.names == c.spec.names


@dataclasses.dataclass(frozen=True)
class _Tonic(ControllerBase):
    """A controller of one parameter: every muscle at ``tonic.u``."""

    spec: ParamSpec = ParamSpec((Param("tonic.u", 0.1, 0.0, 1.0, True, "excitation [1]"),))
    dt: float = 0.005

    def init(self, p):
        return ()

    def step(self, p, state, sensors, t):
        return state, jnp.full(N_MUSCLES, p[0]), {}


def test_adding_a_controller_is_one_registry_entry(monkeypatch):
    """A module's controller + ``from_config`` and one entry in REGISTRY: make builds it (what
    the experiment calls) and the README table lists it. (Config validation reads the
    REGISTRY literal in registry.py, so there the entry is the one line of that file.)"""
    entry = registry.Architecture(lambda opts, ctx: _Tonic(dt=ctx.dt), "every muscle at one level")
    monkeypatch.setitem(registry.REGISTRY, "tonic", entry)
    c = mjxgait.make_controller("tonic", dt=0.01)
    assert isinstance(c, Controller) and c.dt == 0.01
    _, u, _ = c.step(jnp.asarray(c.spec.defaults()), c.init(None), random_sensors(0), 0.0)
    np.testing.assert_allclose(np.asarray(u), 0.1)
    assert "| `tonic` | every muscle at one level |" in registry.markdown_table()


def test_body_facts_reach_the_controllers():
    """The model's facts, not gait2d's, set the SNG slope and the leg geometry."""
    import dataclasses
    other = dataclasses.replace(BODY, body_weight=2 * BODY.body_weight, thigh=0.5, shank=0.45,
                                knee_in_femur=(0.01, -0.5))
    sng = lambda c: dict(zip(c.spec.names, c.spec.defaults()))["reflex.sn_ground.alpha"]  # noqa: E731
    for arch in ("phase4", "reflex"):
        a, b = registry.make(arch, body=BODY), registry.make(arch, body=other)
        assert sng(b) == pytest.approx(2 * sng(a)) and sng(a) == pytest.approx(0.03 * BODY.body_weight)
    rg = registry.make("reflex_gait", body=other)
    assert (rg.thigh, rg.shank) == (0.5, 0.45)
    assert registry.make("muscle8_reflex", body=other).reflex.thigh == 0.5
    assert registry.make("scone_gait", body=other).knee_in_femur == (0.01, -0.5)


@pytest.mark.parametrize("arch", registry.ARCH_NAMES)
def test_every_architecture_is_a_controller(arch):
    c = build(arch)
    assert isinstance(c, Controller) and isinstance(c, ControllerBase)
    hash(c)                                   # a static jit argument
    p = jnp.asarray(c.spec.defaults())
    s = c.init(p)
    s, u, aux = c.step(p, s, random_sensors(0), jnp.float32(0.0))
    assert u.shape == (N_MUSCLES,) and bool(jnp.all(jnp.isfinite(u)))
    assert isinstance(aux, dict)
    sig = c.rhythm_signal(jax.tree_util.tree_map(lambda a: jnp.stack([a, a, a]), aux))
    if "rg" in aux:
        assert sig.shape == (3, 2) and len(c.signal_names) == aux["rg"].shape[1]
        np.testing.assert_array_equal(sig[0], np.asarray(aux["rg"])[0, 0])
    else:
        assert sig is None and c.signal_names == ()


def test_descriptive_hooks():
    ol = build("openloop")
    p = ol.spec.view(jnp.asarray(ol.spec.defaults()))
    assert ol.rhythm_frequency(p.p) == pytest.approx(1.0 / float(p["ol.period"]))
    assert build("single_joint").rhythm_law(75.0) == pytest.approx(eq51_frequency(75.0))
    for arch in ("muscle8", "reflex", "reflex_gait", "muscle8_reflex", "openloop"):
        assert build(arch).rhythm_law(75.0) is None
    assert build("muscle8").rhythm_frequency(build("muscle8").spec.defaults()) is None


#: the four CPG networks take 15-25 s of compile each on a 2-core CPU: under full_check (the
#: by-name reading they check is the same ParamSpec code as the reflex controllers')
HEAVY_REORDER = ("muscle8_reflex", "muscle8", "joint6", "phase4")


@pytest.mark.parametrize("arch", [pytest.param(a, marks=pytest.mark.full_check) if a in HEAVY_REORDER else a
                                  for a in registry.ARCH_NAMES])
def test_reordering_the_spec_changes_nothing(arch):
    """A permuted spec with the correspondingly permuted vector gives the same state, u and
    aux: controllers read parameters by name only."""
    c = build(arch)
    rng = np.random.default_rng(len(arch))

    def perm_of(spec):
        perm = rng.permutation(spec.n_all)
        if spec.n_all > 1 and np.all(perm == np.arange(spec.n_all)):
            perm = np.roll(perm, 1)
        return ParamSpec(tuple(spec.params[i] for i in perm))

    cp = permuted(c, perm_of)
    assert sorted(cp.spec.names) == sorted(c.spec.names)
    assert cp.spec.names != c.spec.names or c.spec.n_all == 1
    p = random_params(c.spec, 1)
    p_perm = p[c.spec.indices(cp.spec.names)]
    a, b = run(c, p), run(cp, p_perm)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-7)
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)


def test_reordering_is_detected():
    """The comparison above is not vacuous: the same vector under a permuted spec (names
    moved, values not) changes the output."""
    c = build("openloop")
    perm = np.roll(np.arange(c.spec.n_all), 1)
    cp = dataclasses.replace(c, spec=ParamSpec(tuple(c.spec.params[i] for i in perm)))
    p = random_params(c.spec, 2)
    assert not np.allclose(np.asarray(run(c, p)[1]), np.asarray(run(cp, p)[1]))
