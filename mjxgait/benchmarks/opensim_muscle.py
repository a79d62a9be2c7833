"""The compliant muscle and its energy model against OpenSim 4.6 (``opensim`` package).

One muscle at a time is driven in both simulators with the same inputs: an MTU length
trajectory l_MT(t) [m] and an activation trajectory a(t) (OpenSim: the muscle's excitation
with ``ignore_activation_dynamics``, so activation = excitation in both). OpenSim: a
``DeGrooteFregly2016Muscle`` (explicit tendon dynamics, the same fibre damping) between the
ground and a body on a prescribed slider, integrated with its variable-step integrator
(accuracy 1e-7), and a ``Bhargava2004SmoothedMuscleMetabolics`` probe. Ours:
:class:`mjxgait.body.muscle.Compliant` at the 1-ms step and
:func:`mjxgait.body.metabolics.bhargava2004`.

:func:`cases` builds the input set of the muscle check (isometric at 5 lengths, ramps at
+-0.5 v_max, activation steps, a gait's MTU trajectory); :func:`compare` runs one case
in both and returns the errors. ``scripts/opensim_muscle_check.py`` prints the table,
``tests/test_muscle_opensim.py`` asserts it.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from mjxgait.body import metabolics as met
from mjxgait.body import muscle as msl

DT = 0.001


@dataclass(frozen=True)
class Case:
    """One input: ``t`` (N,) [s] from 0 at DT, ``lmt`` (N,) [m], ``act`` (N,) in [0, 1]."""
    name: str
    muscle: str
    t: np.ndarray
    lmt: np.ndarray
    act: np.ndarray


def h0918_params(muscle: str, gm=None, tendon_strain: float = 0.049, damping: float = 0.01) -> msl.MuscleParams:
    """MuscleParams (1,) of one gait2d muscle (``soleus_r``...) from the model file."""
    from mjxgait.body import model as mdl
    from mjxgait.core.types import MUSCLE_NAMES
    gm = gm or mdl.load_model("gait2d")
    i = MUSCLE_NAMES.index(muscle)
    v = (gm.fmax[i], gm.lopt[i], gm.lslack[i], gm.pennation[i], gm.vmax[i], tendon_strain, damping)
    return msl.MuscleParams(*(np.asarray([x], np.float32) for x in v))


def cases(muscle: str, p: msl.MuscleParams, gait: dict | None = None) -> list[Case]:
    """The check's inputs for one muscle: isometric at 5 MTU lengths (a = 0.5, 0.4 s),
    stretch and shortening ramps at +-0.5 v_max l_opt (a = 0.5), an activation step
    0.05 -> 0.9 -> 0.05 at the middle length, and ``gait`` = {"t", "lmt", "act"} if given."""
    lopt, ls, al = float(p.lopt[0]), float(p.lslack[0]), float(p.alpha0[0])
    l_mid = ls * 1.02 + lopt * np.cos(al)            # ~ optimal fibre, ~2 % tendon strain
    out = []
    t = np.arange(0, 0.4 + DT / 2, DT)
    for k, f in enumerate((0.85, 0.95, 1.0, 1.05, 1.15)):
        lmt = ls * 1.0 + f * lopt * np.cos(al) + 0.02 * ls
        out.append(Case(f"isometric_{k}", muscle, t, np.full_like(t, lmt), np.full_like(t, 0.5)))
    v = 0.5 * float(p.vmax[0]) * lopt
    t = np.arange(0, 0.3 + DT / 2, DT)
    speed = _plateau(t, 0.1, 0.2)                     # 0 -> 1 -> 0, 10-ms smooth edges
    ramp = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1])) * DT]) * v
    out.append(Case("stretch_0.5vmax", muscle, t, l_mid - 0.5 * v * 0.1 + ramp, np.full_like(t, 0.5)))
    out.append(Case("shorten_0.5vmax", muscle, t, l_mid + 0.5 * v * 0.1 - ramp, np.full_like(t, 0.5)))
    t = np.arange(0, 0.6 + DT / 2, DT)
    a = 0.05 + 0.85 * _plateau(t, 0.1, 0.35)
    out.append(Case("activation_step", muscle, t, np.full_like(t, l_mid), a))
    if gait is not None:
        t = np.arange(0, float(gait["t"][-1] - gait["t"][0]) + DT / 2, DT)
        lmt = np.interp(t, gait["t"] - gait["t"][0], gait["lmt"])
        out.append(Case("gait", muscle, t, lmt, np.interp(t, gait["t"] - gait["t"][0], gait["act"])))
    return out


def _plateau(t, t0, t1, edge=0.01):
    """0 before t0, 1 from t0 + edge to t1, 0 after t1 + edge, with smooth (C1) edges."""
    def smooth(x):
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3 - 2 * x)
    return smooth((t - t0) / edge) - smooth((t - t1) / edge)


@functools.lru_cache(maxsize=1)
def _ours_fn():
    model = msl.Compliant()

    def run(p, lmt, act):
        l0 = model.init(p, lmt[:1], act[:1])

        def body(lm, x):
            lmt_k, a_k = x
            lm, o = model.step(p, lm, lmt_k[None], a_k[None], DT)
            rate = met.bhargava2004(met.muscle_mass(p.fmax, p.lopt), a_k[None], o.fiber_length,
                                    o.fiber_velocity, o.active_force, o.passive_force)
            return lm, (o.tendon_force[0], lm[0], rate.total[0])

        _, out = jax.lax.scan(body, l0, (lmt[1:], act[1:]))
        o0 = model.output(p, l0, jnp.zeros_like(l0), lmt[:1], act[:1])
        return tuple(jnp.concatenate([jnp.asarray(x0).reshape(1), x]) for x0, x in
                     zip((o0.tendon_force[0], l0[0], jnp.nan), out))

    return jax.jit(run)


def run_ours(p: msl.MuscleParams, case: Case) -> dict:
    """Our muscle on ``case``: tendon force [N], fibre length [m], metabolic rate [W], each (N,)."""
    p = msl.MuscleParams(*(jnp.asarray(x) for x in p))
    f, l, e = _ours_fn()(p, jnp.asarray(case.lmt, jnp.float32), jnp.asarray(case.act, jnp.float32))
    return {"force": np.asarray(f, float), "fiber_length": np.asarray(l, float), "metabolic": np.asarray(e, float)}


def slider_rig(osim):
    """A gravity-free OpenSim model with one 1-kg body on a slider ``x`` in [0, 3] m: the rig
    on which a muscle's MTU length is prescribed. Returns (model, body, coordinate)."""
    m = osim.Model()
    m.setGravity(osim.Vec3(0))
    body = osim.Body("slider", 1.0, osim.Vec3(0), osim.Inertia(1e-3))
    m.addBody(body)
    joint = osim.SliderJoint("slide", m.getGround(), body)
    m.addJoint(joint)
    coord = joint.updCoordinate()
    coord.setName("x")
    coord.setRangeMin(0.0)
    coord.setRangeMax(3.0)
    return m, body, coord


def run_opensim(p: msl.MuscleParams, case: Case) -> dict:
    """OpenSim 4.6 on ``case`` at the same sample times (see the module text)."""
    import opensim as osim
    m, body, coord = slider_rig(osim)
    mus = osim.DeGrooteFregly2016Muscle()
    mus.setName("mus")
    mus.set_max_isometric_force(float(p.fmax[0]))
    mus.set_optimal_fiber_length(float(p.lopt[0]))
    mus.set_tendon_slack_length(float(p.lslack[0]))
    mus.set_pennation_angle_at_optimal(float(p.alpha0[0]))
    mus.set_max_contraction_velocity(float(p.vmax[0]))
    mus.set_tendon_strain_at_one_norm_force(float(p.tendon_strain[0]))
    mus.set_fiber_damping(float(p.damping[0]))
    mus.set_ignore_activation_dynamics(True)
    mus.set_ignore_tendon_compliance(False)
    mus.set_tendon_compliance_dynamics_mode("explicit")
    mus.addNewPathPoint("origin", m.getGround(), osim.Vec3(0))
    mus.addNewPathPoint("insertion", body, osim.Vec3(0))
    m.addForce(mus)
    probe = osim.Bhargava2004SmoothedMuscleMetabolics()
    probe.setName("metabolics")
    probe.addMuscle("mus", mus)
    m.addComponent(probe)

    coord.setPrescribedFunction(_linear(osim, case.t, case.lmt))
    coord.setDefaultIsPrescribed(True)
    coord.setDefaultValue(float(case.lmt[0]))
    ctrl = osim.PrescribedController()
    ctrl.addActuator(mus)
    ctrl.prescribeControlForActuator("mus", _linear(osim, case.t, case.act))
    m.addController(ctrl)
    s = m.initSystem()
    mus.setNormalizedTendonForce(s, 0.5)
    m.equilibrateMuscles(s)
    mgr = osim.Manager(m)
    mgr.setIntegratorAccuracy(1e-7)
    mgr.setIntegratorMaximumStepSize(DT)
    mgr.initialize(s)
    out = {"force": [], "fiber_length": [], "metabolic": []}
    basal = probe.get_basal_coefficient() * 1.0        # x the 1-kg slider body, the only mass
    for k, t in enumerate(case.t):
        if k:
            s = mgr.integrate(float(t))
        s2 = osim.State(s)
        m.realizeDynamics(s2)
        out["force"].append(mus.getTendonForce(s2))
        out["fiber_length"].append(mus.getFiberLength(s2))
        out["metabolic"].append(probe.getTotalMetabolicRate(s2) - basal)
    return {k: np.asarray(v) for k, v in out.items()}


def _linear(osim, t, y):
    """An OpenSim natural cubic spline (``SimmSpline``) through the samples (t, y)."""
    f = osim.SimmSpline()
    for a, b in zip(t, y):
        f.addPoint(float(a), float(b))
    return f


def compare(p: msl.MuscleParams, case: Case, skip_s: float = 0.02) -> dict:
    """Errors of ours against OpenSim on one case, after the first ``skip_s`` [s]:
    tendon force RMS / F_max, fibre length RMS / l_opt, and the metabolic energy of the
    case (sum of the rate) relative to OpenSim's, with both energies [J]."""
    a, b = run_ours(p, case), run_opensim(p, case)
    k = case.t >= skip_s
    fmax, lopt = float(p.fmax[0]), float(p.lopt[0])
    e_ours = float(np.sum(a["metabolic"][k]) * DT)
    e_os = float(np.sum(b["metabolic"][k]) * DT)
    return {"case": case.name, "muscle": case.muscle,
            "force_rms_fmax": float(np.sqrt(np.mean((a["force"][k] - b["force"][k]) ** 2)) / fmax),
            "fiber_rms_lopt": float(np.sqrt(np.mean((a["fiber_length"][k] - b["fiber_length"][k]) ** 2)) / lopt),
            "energy_ours_j": e_ours, "energy_opensim_j": e_os,
            "energy_rel": abs(e_ours - e_os) / max(abs(e_os), 1e-9)}
