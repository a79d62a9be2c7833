"""The config schema, declared once: one frozen dataclass per TOML section, each field's
metadata carrying its one-line doc, its range [lo, hi] (inclusive, None = unbounded),
its choices or ``positive`` (> 0). Standard library only: a config is validated before jax
and mujoco are imported (the CLIs' fast errors).

From the dataclasses, :mod:`mjxgait.scenario.config` derives the defaults dict, the
validation rules and the resolved :class:`~mjxgait.scenario.config.Config` (a subclass of
:class:`ConfigSchema` with ``with_``); :func:`config_table` writes the README's key table.
The body and search layers take the sections directly: :class:`HarnessConfig` is the
``[harness]`` section, ``SimConfig.from_sections`` and ``CMAConfig.from_section`` read the
``[sim]``/``[harness]`` and ``[optimizer]`` sections. Lists are tuples, open tables
(arbitrary keys, validated by their consumers) :class:`FrozenTable`. The
``controller.arch`` and ``muscle.model`` choices are their registries' keys, injected by the scenario layer.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar

from mjxgait.core.schema_base import FrozenTable, freeze, thaw

def key(default: Any, doc: str, *, range: tuple | None = None, choices: tuple | None = None,
        positive: bool = False) -> Any:
    """A config key: its default (a list becomes a tuple), one-line doc and rules."""
    meta = {"doc": doc, "range": range, "choices": choices, "positive": positive}
    return dataclasses.field(default=freeze(default), metadata=meta)


def table(default: Mapping, doc: str) -> Any:
    """An open table (arbitrary keys, validated by its consumer), default ``default``."""
    return dataclasses.field(default=FrozenTable(default), metadata={"doc": doc, "open": True})


def section(cls: type, doc: str) -> Any:
    """A nested section (a table of fixed keys), default all of its defaults."""
    return dataclasses.field(default_factory=cls, metadata={"doc": doc, "section": cls})


class Section:
    """Shared by the sections: ``to_dict()`` (the plain TOML/JSON values) and, on
    construction, the checks of every field's range, choices and sign (ValueError)."""
    KEY: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            m = f.metadata
            if m.get("range") or m.get("choices") or m.get("positive"):
                check_value(f"{self.KEY}.{f.name}".lstrip("."), getattr(self, f.name),
                            m.get("choices"), m.get("positive"), m.get("range") or (None, None))

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (v.to_dict() if isinstance(v := getattr(self, f.name), Section) else thaw(v))
                for f in dataclasses.fields(self)}


def check_value(dotted: str, val: Any, choices: tuple | None, positive: bool | None,
                rng: tuple) -> None:
    """ValueError (the config loader's message) unless ``val`` is one of ``choices``, > 0
    where ``positive``, and inside ``rng`` = (lo, hi) (None = unbounded)."""
    if choices is not None and val not in choices:
        raise ValueError(f"config key {dotted!r} must be one of {choices}, got {val!r}")
    if positive and not val > 0:
        raise ValueError(f"config key {dotted!r} must be > 0, got {val!r}")
    lo, hi = rng
    if (lo is not None and val < lo) or (hi is not None and val > hi):
        raise ValueError(f"config key {dotted!r} must be in [{lo}, {'inf' if hi is None else hi}], got {val!r}")


@dataclasses.dataclass(frozen=True)
class SimSection(Section):
    """``[sim]``: time steps [s], start state, fall criteria, pushes, batching."""
    KEY: ClassVar[str] = "sim"
    control_dt: float = key(0.005, "controller tick [s], a multiple of the model timestep", positive=True,
                            range=(0.0, 0.1))
    record_dt: float = key(0.01, "trajectory sampling [s], a multiple of control_dt", positive=True,
                           range=(0.0, 1.0))
    timestep: float = key(0.0, "physics step [s]; 0 = the model's own", range=(0.0, 0.01))
    iterations: int = key(0, "solver iterations; 0 = the model's own", range=(0, 1000))
    ls_iterations: int = key(0, "line-search iterations; 0 = the model's own", range=(0, 1000))
    fall_height: float = key(0.55, "pelvis height [m] under which a candidate has fallen", range=(0.0, 2.0))
    max_trunk_lean: float = key(1.0, "|trunk angle| [rad] over which a candidate has fallen",
                                range=(0.0, math.pi))
    init_speed: float = key(0.0, "initial forward pelvis speed [m/s]", range=(-5.0, 5.0))
    init_pose: str = key("stand", "start posture: the stand keyframe or mid-stride at right heel strike",
                         choices=("stand", "walk"))
    chunk: int = key(0, "candidates per device chunk (lax.map); 0 = the whole population", range=(0, None))
    unroll: int = key(1, "unroll factor of the physics sub-step loop (speed only)", positive=True,
                      range=(1, 1000))
    slope_deg: float = key(0.0, "ground slope [deg], > 0 uphill (gravity tilted in the sagittal plane)",
                           range=(-20.0, 20.0))
    push_force: float = key(0.0, "horizontal pelvis pushes [N] (SCONE's perturbed-gait protocol); 0 = none",
                            range=(0.0, 2000.0))
    push_duration_s: float = key(0.2, "each push lasts this long [s]", range=(0.0, 10.0))
    push_start_s: float = key(3.0, "the first push (backward) [s]", range=(0.0, 3600.0))
    push_interval_s: float = key(2.0, "then every interval, alternating forward / backward [s]",
                                 range=(0.01, 3600.0))
    push_offset: tuple[float, ...] = key([], "[x, z] point of the push in the pelvis frame [m]; [] = the pelvis COM")
    init_state: str = key("", "named start state over init_pose: `sweeps/init_states/<name>.json` or a path; "
                              "\"\" = none")
    scone_measure: str = key("", "report SCONE's objective (min_velocity 1.0 | 0.5 m/s); \"\" = none",
                             choices=("", "gait10", "gait05"))
    remat: bool = key(False, "jax.checkpoint per record sample: reverse mode stores one carry per sample "
                             "(same values, less memory)")


@dataclasses.dataclass(frozen=True)
class MuscleSection(Section):
    """``[muscle]``: muscle model, which muscles use it, tendon strain at F_max, fibre damping."""
    KEY: ClassVar[str] = "muscle"
    model: str = key("rigid", "the muscle model: a name of mjxgait.body.muscle.MUSCLE_MODELS "
                     "(rigid = MuJoCo muscles, compliant = elastic tendon)")
    muscles: tuple[str, ...] = key([], "the compliant muscles: base names (soleus) or full (soleus_r); [] = all")
    tendon_strain: float = key(0.049, "tendon strain at F_max (De Groote 2016 / OpenSim default)",
                               range=(0.005, 0.2))
    fiber_damping: float = key(0.01, "fibre damping [F_max per v_max l_opt]", range=(0.0, 1.0))


@dataclasses.dataclass(frozen=True)
class HarnessConfig(Section):
    """``[harness]``: the supportive harness (thesis §3.1.0.2 Eq. 3.2, §3.3.2.1), an elastic
    from a rail at ``anchor_height`` to an attachment point on the trunk (hashable; the
    rollout's static setting, :mod:`mjxgait.body.harness`). ``anchor_height`` <= 0: the
    standing attachment height + L0 + 0.03 m (gait2d: 2.176 m at the shoulders, 1.676 m at
    the pelvis; about 25 % of body weight at the stand pose). ``damping`` <= 0: 400 N s/m
    (about 0.3 of critical for the whole body on k). ``follow``: the anchor's x follows the
    whole-body COM (thesis), the attachment point (a purely vertical pull) or the mean x of
    the four foot spheres (GAIT2DE; can run away once the feet leave the floor).
    ``attach_height`` 0.5 = shoulders, as in the thesis's OpenSim model (Fig. 3.6), which
    hangs the body below the attachment so the trunk cannot tip over; 0 = pelvis (GAIT2DE),
    where a relaxed trunk falls backwards around the pelvis."""
    KEY: ClassVar[str] = "harness"
    enabled: bool = key(True, "switch")
    k: float = key(5000.0, "stiffness [N/m] (Eq. 3.2)", range=(0.0, 1e6))
    rest_length: float = key(0.7, "rest length L0 [m]", positive=True, range=(0.0, 3.0))
    anchor_height: float = key(0.0, "absolute rail height [m]; 0 = attachment height + L0 + 0.03 m",
                               range=(0.0, 5.0))
    damping: float = key(0.0, "viscous coefficient on the stretch rate [N s/m]; 0 = 400", range=(0.0, 1e5))
    follow: str = key("com", "the anchor x follows: whole-body COM, the attachment point, the feet",
                      choices=("com", "pelvis", "feet"))
    attach_height: float = key(0.5, "attachment [m] above the pelvis origin along the trunk; 0.5 = shoulders",
                               range=(0.0, 2.0))
    window_s: tuple[float, ...] = key([], "[t0, t1]: the harness acts only for t0 <= t < t1 [s]; [] = always")

    def __post_init__(self) -> None:
        super().__post_init__()
        w = self.window_s
        if (len(w) not in (0, 2) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w)
                or (w and not w[0] < w[1])):
            raise ValueError(f"harness.window_s must be [] or [t0, t1] with t0 < t1, got {list(w)}")


@dataclasses.dataclass(frozen=True)
class ControllerSection(Section):
    """``[controller]``: architecture, fixed/freed parameter names, options (open table)."""
    KEY: ClassVar[str] = "controller"
    arch: str = key("openloop", "the architecture: a name of mjxgait.spinal.registry.REGISTRY")
    fixed: tuple[str, ...] = key([], "parameter names held at their defaults")
    free: tuple[str, ...] = key([], "parameter names freed (overrides fixed / the spec)")
    options: FrozenTable = table({}, "architecture-specific options (open table)")


@dataclasses.dataclass(frozen=True)
class MLRSection(Section):
    """``[mlr]``: constant sigma_s (> 0 replaces the schedule) and schedules (open table)."""
    KEY: ClassVar[str] = "mlr"
    sigma_s: float = key(0.0, "> 0: one constant sigma_s for every CPG (replaces the schedules)")
    schedules: FrozenTable = table({}, "open table: signal -> [[t, value], ...]")


@dataclasses.dataclass(frozen=True)
class ObjectiveSection(Section):
    """``[objective]``: term weights (open table) and the scoring settings."""
    KEY: ClassVar[str] = "objective"
    weights: FrozenTable = table({"xcorr": 1.0, "distance": 0.05},
                                 "term -> weight (open table, mjxgait.analysis.objectives)")
    signals: str = key("joints", "the reference signals the xcorr term compares",
                       choices=("joints", "joints+emg", "joints+grf", "joints+emg+grf"))
    period_min: float = key(0.8, "shortest candidate gait period [s]", range=(0.0, 10.0))
    period_max: float = key(2.0, "longest candidate gait period [s]", range=(0.0, 10.0))
    n_periods: int = key(25, "candidate periods between period_min and period_max", positive=True,
                         range=(1, 1000))
    n_shifts: int = key(40, "phase shifts tried per period", positive=True, range=(1, 1000))
    skip_s: float = key(0.5, "start-up left out of the score [s]", range=(0.0, 3600.0))
    target_speed: float = key(1.3, "target forward speed [m/s]", range=(0.0, 10.0))
    target_foot_load: float = key(0.8, "mean vertical GRF target [BW] (0.8 with harness, 1.0 without)")
    speed_band: tuple[float, ...] = key([1.1, 1.4], "[lo, hi] [m/s]: the speed_band term costs nothing inside")
    grf_threshold: float = key(1.5, "grf_excess term: per-foot vertical GRF above this [BW] is penalised")
    trunk_target: float = key(0.0, "trunk term: RMS lean about this target [rad]")
    robust_starts: int = key(1, "> 1: score each candidate from this many perturbed starts", positive=True,
                             range=(1, 1000))
    robust_speed: float = key(0.05, "half-range of their initial forward-speed offsets [m/s]", range=(0.0, 5.0))
    robust_reduce: str = key("min", "reduction over the starts (optimiser fitness only)", choices=("min", "mean"))


@dataclasses.dataclass(frozen=True)
class FidelitySection(Section):
    """``[optimizer.fidelity]``: multi-fidelity evaluation (mjxgait.search.fidelity), off when empty."""
    KEY: ClassVar[str] = "optimizer.fidelity"
    stages_s: tuple[float, ...] = key([], "stage end times [s] before the full duration, increasing")
    keep: tuple[float, ...] = key([], "fraction of the population continuing after each stage")


@dataclasses.dataclass(frozen=True)
class OptimizerSection(Section):
    """``[optimizer]``: CMA-ES, restarts, devices, checkpoints, refinement, fidelity."""
    KEY: ClassVar[str] = "optimizer"
    strategy: str = key("cma", "full or separable (diagonal) CMA-ES", choices=("cma", "sep_cma"))
    population: int = key(16, "candidates per generation", positive=True, range=(1, 10**7))
    generations: int = key(6, "generations (per run; --resume continues)", range=(0, 10**6))
    sigma_init: float = key(0.15, "initial step, fraction of each parameter range", positive=True,
                            range=(0.0, 10.0))
    bounds: str = key("reflect", "box handling (mjxgait.search.cmaes)", choices=("reflect", "sigmoid"))
    restarts: int = key(0, "IPOP restarts at most", range=(0, 1000))
    devices: int = key(1, "shard the population over N local devices; 0 = all; a run of several processes uses all of theirs (docs/distributed.md)")
    checkpoint_every: int = key(1, "generations between checkpoints", range=(0, None))
    init: str = key("defaults", "initial mean: parameter defaults or `sweeps/params/<name>.json`",
                    choices=("defaults", "shipped"))
    refine_steps: int = key(-1, "gradient refinement steps after the search; -1 = the problem class's",
                            range=(-1, 10**6))
    refine_lr: float = key(0.0, "its Adam step; 0 = the class's (off on contact problems)", range=(0.0, 10.0))
    refine_clip: float = key(1.0, "its gradient-norm clip", range=(0.0, None))
    refine_duration_s: float = key(0.0, "its horizon [s]; 0 = the class's", range=(0.0, 3600.0))
    refine_perturb: int = key(-1, "Gaussian-smoothing perturbations per step; -1 = the class's, 0 = none",
                              range=(-1, 4096))
    refine_perturb_scale: float = key(0.0, "their scale [z units]; 0 = the class's", range=(0.0, 10.0))
    refine_remat: bool = key(True, "the refinement's rollouts use sim.remat (memory of reverse mode)")
    max_wall_s: float = key(0.0, "> 0: end the search (normally) after this many seconds of this run")
    islands: int = key(1, "independent CMA-ES islands searched in one batch (mjxgait.portfolio); "
                          "the sweep runs one", positive=True, range=(1, 4096))
    island_overrides: tuple[FrozenTable, ...] = key([], "tables cycled over the islands: init, sigma_init, target_speed, "
                                      "speed_band, weights (keys that leave the compiled shapes alone)")
    verify_every: int = key(1, "portfolio: generations between re-evaluations of the islands' proposed bests",
                            positive=True, range=(1, 10**6))
    verify_tol: float = key(0.02, "portfolio: a proposed best reproduces if re-evaluated alone and under the "
                                  "scenarios it scores at least its batch score minus this", range=(0.0, None))
    verify_alone: bool = key(True, "portfolio: re-simulate each proposal alone (one at a time); false = all "
                                   "proposals in one verification batch (a GPU: K x S rows in one rollout)")
    fidelity: FidelitySection = section(FidelitySection, "multi-fidelity stages")

    def __post_init__(self) -> None:
        super().__post_init__()
        for i, t in enumerate(self.island_overrides):
            if not isinstance(t, Mapping):
                raise ValueError(f"optimizer.island_overrides[{i}] must be a table, got {t!r}")


@dataclasses.dataclass(frozen=True)
class ScenariosSection(Section):
    """``[scenarios]``: the extra scenarios each candidate is scored under beside the nominal
    start (mjxgait.scenario.scenarios), and how the scores combine."""
    KEY: ClassVar[str] = "scenarios"
    extra: tuple[FrozenTable, ...] = key([], "tables of name, speed_offset / init_speed [m/s], push_force [N], push_duration_s, "
                           "push_start_s, push_interval_s [s], slope_deg; [] = the nominal start only")
    reduce: str = key("min", "fitness over nominal + extra: the min, the mean, or weighted (nominal_weight "
                             "x nominal + the rest x the mean of the extra)", choices=("min", "mean", "weighted"))
    nominal_weight: float = key(0.5, "the nominal run's weight of reduce = weighted", range=(0.0, 1.0))

    def __post_init__(self) -> None:
        super().__post_init__()
        for i, t in enumerate(self.extra):
            if not isinstance(t, Mapping):
                raise ValueError(f"scenarios.extra[{i}] must be a table, got {t!r}")


@dataclasses.dataclass(frozen=True)
class OutputSection(Section):
    """``[output]``: figures and video of the report."""
    KEY: ClassVar[str] = "output"
    figures: bool = key(True, "write the report's figures")
    video: bool = key(True, "write video.mp4")
    video_fps: int = key(30, "video frame rate", range=(1, 240))
    video_quality: str = key("fast", "video look: fast (no shadows, floor reflection or multisampling: "
                                     "~9x cheaper on a CPU) or full (the model's own look)",
                             choices=("fast", "full"))


@dataclasses.dataclass(frozen=True)
class ConfigSchema(Section):
    """The whole config: the top-level keys and one section per table (the embedded default
    is a small sweep that finishes in minutes on a 2-core CPU; ``sweeps/default.toml``)."""
    name: str = key("default", "the config's name (a file's own name, else its stem; never inherited)")
    seed: int = key(0, "random seed of the search", range=(0, 2**31 - 1))
    duration_s: float = key(2.0, "simulated time [s]", positive=True, range=(0.0, 3600.0))
    model: str = key("gait2d", "`models/<name>.xml` or a path")
    sim: SimSection = section(SimSection, "the rollout")
    muscle: MuscleSection = section(MuscleSection, "the muscle model")
    harness: HarnessConfig = section(HarnessConfig, "the supportive harness")
    controller: ControllerSection = section(ControllerSection, "the spinal controller")
    mlr: MLRSection = section(MLRSection, "the MLR drive")
    objective: ObjectiveSection = section(ObjectiveSection, "the fitness")
    optimizer: OptimizerSection = section(OptimizerSection, "the search")
    scenarios: ScenariosSection = section(ScenariosSection, "the robustness scenarios")
    output: OutputSection = section(OutputSection, "the report")


# -- derived from the dataclasses --------------------------------------------------------------
def meta_of(cls: type, name: str) -> Mapping[str, Any]:
    """The metadata (doc, range, choices, positive; open, section) of field ``name``."""
    return next(f for f in dataclasses.fields(cls) if f.name == name).metadata


def default_of(cls: type, name: str) -> Any:
    """The default of field ``name`` of the section ``cls``."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _walk(cls: type, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field]]:
    """(dotted key, field) of every key, nested sections' keys after their table's."""
    for f in dataclasses.fields(cls):
        yield prefix + f.name, f
        if "section" in f.metadata:
            yield from _walk(f.metadata["section"], f"{prefix}{f.name}.")


def defaults(cls: type = ConfigSchema) -> dict[str, Any]:
    """The plain nested defaults dict (lists, dicts) in declaration order."""
    return cls().to_dict()


def open_tables(cls: type = ConfigSchema) -> set[str]:
    """Dotted names of the open tables."""
    return {k for k, f in _walk(cls) if f.metadata.get("open")}


def rules(cls: type = ConfigSchema) -> dict[str, tuple]:
    """{dotted key: (choices, positive, (lo, hi))} of every key that has a rule."""
    out = {}
    for k, f in _walk(cls):
        m = f.metadata
        if m.get("choices") or m.get("positive") or m.get("range"):
            out[k] = (m.get("choices"), bool(m.get("positive")), m.get("range") or (None, None))
    return out


def _literal(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {_literal(x)}" for k, x in v.items()) + "}"
    return f'"{v}"' if isinstance(v, str) else repr(v)


def config_table(cls: type = ConfigSchema, key_rules: Mapping[str, tuple] | None = None) -> str:
    """The README's table of every config key: key, default, allowed values, meaning
    (Markdown; tests/test_config.py keeps the README's copy equal). ``key_rules``: the rules
    of :func:`rules` with the registries' choices injected (:data:`mjxgait.scenario.config.RULES`)."""
    rows = ["| key | default | allowed | meaning |", "|---|---|---|---|"]
    r = rules(cls) if key_rules is None else key_rules
    for k, f in _walk(cls):
        m = f.metadata
        if "section" in m:
            continue
        choices, positive, (lo, hi) = r.get(k, (None, False, (None, None)))
        allowed = []
        if choices:
            allowed.append(" \\| ".join(f"`{_literal(c)}`" for c in choices))
        num = lambda x: f"{x:g}" if isinstance(x, float) else str(x)    # noqa: E731
        if positive and not lo:
            allowed.append(f"(0, {'inf' if hi is None else num(hi)}]")
        elif lo is not None or hi is not None:
            allowed.append(f"[{'-inf' if lo is None else num(lo)}, {'inf' if hi is None else num(hi)}]")
        if m.get("open"):
            allowed.append("open table")
        rows.append(f"| `{k}` | `{_literal(default_of_dotted(cls, k))}` | {', '.join(allowed)} | "
                    f"{m['doc'].replace('|', chr(92) + '|')} |")
    return "\n".join(rows)


def default_of_dotted(cls: type, dotted: str) -> Any:
    """The default of the dotted key ``dotted`` (``"optimizer.fidelity.keep"``)."""
    *tables, name = dotted.split(".")
    for t in tables:
        cls = meta_of(cls, t)["section"]
    return default_of(cls, name)
