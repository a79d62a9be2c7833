"""Declarative sweep/simulation configs: TOML files in ``sweeps/`` over the embedded
defaults, ``--set key=value`` overrides, strict validation.

Every key that may appear is in :data:`DEFAULTS`; an unknown key, a wrong type or a bad
value raises :class:`ConfigError` with the offending dotted key (and a suggestion for a
misspelling). Tables listed in :data:`OPEN_TABLES` take arbitrary keys (e.g. MLR
schedules and objective weights); their consumers validate them.

:func:`load_config` returns a :class:`Config`: frozen dataclasses, one per section
(``cfg.optimizer.population``, ``cfg.objective.weights``), lists as tuples and open tables as
read-only mappings. ``cfg.with_(duration_s=1.0)`` (dotted keys: ``cfg.with_({"objective.skip_s":
0.1})``) is a validated derived copy; ``cfg.to_dict()`` the plain nested dict and
:func:`to_toml` its TOML (the run folder's ``config.toml``, which loads back equal).

A file may name a parent, ``extends = "muscle8_walk"`` (a name or path, looked up next to
the file first, then as in :func:`resolve_config_path`). The parent is resolved first
(chains allowed, cycles rejected); the file's keys override it the way a file overrides the
defaults: tables merge key by key, an open table given in the file replaces the parent's as
a whole. ``name`` is never inherited (the file's own ``name``, else its stem).
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import tomllib
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from mjxgait.core.errors import ConfigError, ConfigWarning  # noqa: F401  (re-exported)
from mjxgait.core.resources import sweeps_dir

SWEEPS_DIR = sweeps_dir()       # the package's copy in a wheel, else the repository's sweeps/


def _arch_names() -> tuple[str, ...]:
    """The keys of :data:`mjxgait.spinal.registry.REGISTRY`, read from that file's source
    (``ast``), so that validating a config imports neither jax nor mujoco (the CLIs check
    their input before those imports; a test keeps this equal to the imported registry).
    Falls back to importing the registry if the source cannot be read."""
    import ast
    src = Path(__file__).resolve().parents[1] / "spinal" / "registry.py"
    try:
        for node in ast.parse(src.read_text()).body:
            if (isinstance(node, ast.AnnAssign) and getattr(node.target, "id", None) == "REGISTRY"
                    and isinstance(node.value, ast.Dict)):
                return tuple(k.value for k in node.value.keys)
    except (OSError, SyntaxError, AttributeError):
        pass
    from mjxgait.spinal.registry import ARCH_NAMES
    return ARCH_NAMES


ARCH_NAMES: tuple[str, ...] = _arch_names()


# The embedded default: a small sweep that finishes in minutes on a 2-core CPU.
# `sweeps/default.toml` holds the same values (a test keeps them equal).
DEFAULTS: dict[str, Any] = {
    "name": "default",
    "seed": 0,
    "duration_s": 2.0,
    "model": "gait2d",
    "sim": {
        "control_dt": 0.005,
        "record_dt": 0.01,
        "timestep": 0.0,            # 0 = the model's own
        "iterations": 0,            # 0 = the model's own solver iterations
        "ls_iterations": 0,
        "fall_height": 0.55,
        "max_trunk_lean": 1.0,
        "init_speed": 0.0,
        "init_pose": "stand",       # "stand" | "walk" (mid-stride, right heel strike; sim.py)
        "chunk": 0,                 # candidates per device chunk, 0 = whole population
        "unroll": 1,                # unroll factor of the physics sub-step loop (speed only)
        "slope_deg": 0.0,           # ground slope [deg], > 0 uphill (gravity tilted in the sagittal plane)
        "push_force": 0.0,          # [N] horizontal pelvis pushes (SCONE's perturbed-gait protocol); 0 = none
        "push_duration_s": 0.2,     # each push lasts this long [s]
        "push_start_s": 3.0,        # the first push (backward) [s]
        "push_interval_s": 2.0,     # then every interval, alternating forward / backward [s]
        "push_offset": [],          # [x, z] point of the push in the pelvis frame [m]; [] = the pelvis COM
        "init_state": "",           # named start state over init_pose: sweeps/init_states/<name>.json or a path; "" = none
        "scone_measure": "",        # "gait10" | "gait05": report SCONE's objective (min_velocity 1.0 | 0.5 m/s)
    },
    "muscle": {
        "model": "rigid",           # "rigid" (MuJoCo muscles) | "compliant" (elastic tendon, mjxgait.body.muscle)
        "muscles": [],              # the compliant ones: base names ("soleus") or full ("soleus_r"); [] = all
        "tendon_strain": 0.049,     # tendon strain at F_max (De Groote 2016 / OpenSim default)
        "fiber_damping": 0.01,      # fibre damping [F_max per v_max l_opt]
    },
    "harness": {
        "enabled": True,
        "k": 5000.0,
        "rest_length": 0.7,
        "anchor_height": 0.0,       # 0 = model default
        "damping": 0.0,             # 0 = model default
        "window_s": [],             # [t0, t1]: the harness acts only for t0 <= t < t1 [s]; [] = always
    },
    "controller": {
        "arch": "openloop",
        "fixed": [],                # parameter names held at their defaults
        "free": [],                 # parameter names freed (overrides `fixed` / spec)
        "options": {},              # architecture-specific options (open table)
    },
    "mlr": {
        "sigma_s": 0.0,             # > 0: one constant sigma_s for every CPG (replaces schedule)
        "schedules": {},            # open table: signal -> [[t, value], ...]
    },
    "objective": {
        "weights": {"xcorr": 1.0, "distance": 0.05},   # open table, see mjxgait.analysis.objectives
        "signals": "joints",        # "joints" | "joints+emg" | "joints+grf" | "joints+emg+grf"
        "period_min": 0.8,
        "period_max": 2.0,
        "n_periods": 25,
        "n_shifts": 40,
        "skip_s": 0.5,
        "target_speed": 1.3,
        "target_foot_load": 0.8,    # [BW] mean vertical GRF target (0.8 with harness, 1.0 without)
        "speed_band": [1.1, 1.4],   # [m/s] speed_band term: no cost inside [lo, hi]
        "grf_threshold": 1.5,       # [BW] grf_excess term: per-foot vGRF above this is penalised
        "trunk_target": 0.0,        # [rad] trunk term: RMS lean about this target
        "robust_starts": 1,         # > 1: score each candidate from this many perturbed starts
        "robust_speed": 0.05,       # half-range of their initial forward-speed offsets [m/s]
        "robust_reduce": "min",     # "min" | "mean" over the starts (optimiser fitness only)
    },
    "optimizer": {
        "strategy": "cma",          # "cma" | "sep_cma"
        "population": 16,
        "generations": 6,
        "sigma_init": 0.15,         # initial step, fraction of each parameter range
        "bounds": "reflect",        # "reflect" | "sigmoid" (mjxgait.search.cmaes)
        "restarts": 0,
        "devices": 1,               # shard the population over N local devices; 0 = all
        "checkpoint_every": 1,
        "init": "defaults",         # initial mean: "defaults" | "shipped" (sweeps/params/<name>.json)
        "refine_steps": -1,         # gradient refinement after the search; -1 = the problem
        "refine_lr": 0.0,           #   class's default (mjxgait.search.refine.REFINE_DEFAULTS: off on
        "refine_clip": 1.0,         #   contact problems), 0 = off; lr, horizon, perturbation
        "refine_duration_s": 0.0,   #   scale 0 / perturb -1 = class default
        "refine_perturb": -1,       # Gaussian-smoothing perturbations per step (0 = none)
        "refine_perturb_scale": 0.0,  # their scale in z units
        "max_wall_s": 0.0,          # > 0: end the search (normally) after this many seconds of this run
        "fidelity": {               # multi-fidelity evaluation (mjxgait.search.fidelity); off when empty
            "stages_s": [],         # stage end times [s] before the full duration, increasing
            "keep": [],             # fraction of the population continuing after each stage
        },
    },
    "output": {
        "figures": True,
        "video": True,
        "video_fps": 30,
    },
}

OPEN_TABLES = {"controller.options", "mlr.schedules", "objective.weights"}
CHOICES = {
    "controller.arch": ARCH_NAMES,              # mjxgait.spinal.registry
    "objective.signals": ("joints", "joints+emg", "joints+grf", "joints+emg+grf"),
    "optimizer.strategy": ("cma", "sep_cma"),
    "optimizer.bounds": ("reflect", "sigmoid"),
    "optimizer.init": ("defaults", "shipped"),
    "objective.robust_reduce": ("min", "mean"),
    "sim.init_pose": ("stand", "walk"),
    "sim.scone_measure": ("", "gait10", "gait05"),    # mjxgait.analysis.scone_measure
    "muscle.model": ("rigid", "compliant"),
}
POSITIVE = {"duration_s", "sim.control_dt", "sim.record_dt", "sim.unroll", "objective.robust_starts",
            "optimizer.population",
            "optimizer.sigma_init", "objective.n_periods", "objective.n_shifts"}
# Sane / physical ranges [lo, hi] (inclusive, None = unbounded), checked when a value is read
# so that an absurd value fails at once, before any compile: e.g. duration_s <= 1 h of
# simulated time (the record buffers hold duration_s / record_dt samples per candidate).
RANGES = {
    "duration_s": (0.0, 3600.0), "seed": (0, 2**31 - 1),
    "sim.control_dt": (0.0, 0.1), "sim.record_dt": (0.0, 1.0), "sim.timestep": (0.0, 0.01),
    "sim.iterations": (0, 1000), "sim.ls_iterations": (0, 1000), "sim.fall_height": (0.0, 2.0),
    "sim.max_trunk_lean": (0.0, math.pi), "sim.init_speed": (-5.0, 5.0), "sim.chunk": (0, None),
    "sim.unroll": (1, 1000), "sim.slope_deg": (-20.0, 20.0), "sim.push_force": (0.0, 2000.0),
    "sim.push_duration_s": (0.0, 10.0), "sim.push_start_s": (0.0, 3600.0), "sim.push_interval_s": (0.01, 3600.0),
    "harness.k": (0.0, 1e6), "harness.rest_length": (0.0, 3.0), "harness.anchor_height": (0.0, 5.0),
    "harness.damping": (0.0, 1e5),
    "muscle.tendon_strain": (0.005, 0.2), "muscle.fiber_damping": (0.0, 1.0),
    "objective.period_min": (0.0, 10.0), "objective.period_max": (0.0, 10.0),
    "objective.n_periods": (1, 1000), "objective.n_shifts": (1, 1000), "objective.skip_s": (0.0, 3600.0),
    "objective.target_speed": (0.0, 10.0), "objective.robust_starts": (1, 1000),
    "objective.robust_speed": (0.0, 5.0),
    "optimizer.population": (1, 10**7), "optimizer.generations": (0, 10**6),
    "optimizer.sigma_init": (0.0, 10.0), "optimizer.restarts": (0, 1000),
    "optimizer.checkpoint_every": (0, None), "optimizer.refine_steps": (-1, 10**6),
    "optimizer.refine_lr": (0.0, 10.0), "optimizer.refine_clip": (0.0, None),
    "optimizer.refine_duration_s": (0.0, 3600.0), "optimizer.refine_perturb": (-1, 4096),
    "optimizer.refine_perturb_scale": (0.0, 10.0), "output.video_fps": (1, 240),
}


def _walk(defaults: dict, given: dict, prefix: str, out: dict) -> None:
    for key, val in given.items():
        dotted = f"{prefix}{key}"
        if key not in defaults:
            close = difflib.get_close_matches(key, list(defaults), n=1)
            hint = f" (did you mean {prefix + close[0]!r}?)" if close else ""
            raise ConfigError(f"unknown config key {dotted!r}{hint}")
        ref = defaults[key]
        if isinstance(ref, dict) and dotted not in OPEN_TABLES:
            if not isinstance(val, dict):
                raise ConfigError(f"config key {dotted!r} must be a table")
            _walk(ref, val, dotted + ".", out[key])
        else:
            out[key] = _coerce(dotted, ref, val)


def _coerce(dotted: str, ref: Any, val: Any) -> Any:
    if isinstance(ref, bool):
        if not isinstance(val, bool):
            raise ConfigError(f"config key {dotted!r} must be true/false, got {val!r}")
    elif isinstance(ref, int):
        if isinstance(val, bool) or not isinstance(val, int):
            raise ConfigError(f"config key {dotted!r} must be an integer, got {val!r}")
    elif isinstance(ref, float):
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise ConfigError(f"config key {dotted!r} must be a number, got {val!r}")
        val = float(val)
        if not math.isfinite(val):
            raise ConfigError(f"config key {dotted!r} must be finite, got {val!r}")
    elif isinstance(ref, str):
        if not isinstance(val, str):
            raise ConfigError(f"config key {dotted!r} must be a string, got {val!r}")
    elif isinstance(ref, list):
        if not isinstance(val, list):
            raise ConfigError(f"config key {dotted!r} must be a list, got {val!r}")
    elif isinstance(ref, dict):
        if not isinstance(val, dict):
            raise ConfigError(f"config key {dotted!r} must be a table, got {val!r}")
    if dotted in CHOICES and val not in CHOICES[dotted]:
        raise ConfigError(f"config key {dotted!r} must be one of {CHOICES[dotted]}, got {val!r}")
    if dotted in POSITIVE and not val > 0:
        raise ConfigError(f"config key {dotted!r} must be > 0, got {val!r}")
    lo, hi = RANGES.get(dotted, (None, None))
    if (lo is not None and val < lo) or (hi is not None and val > hi):
        raise ConfigError(f"config key {dotted!r} must be in [{lo}, {'inf' if hi is None else hi}], got {val!r}")
    return val


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"a.b=1.5"`` -> (["a", "b"], 1.5). Values are TOML literals; bare words are strings."""
    if "=" not in text:
        raise ConfigError(f"--set expects key=value, got {text!r}")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if not key:
        raise ConfigError(f"--set expects key=value, got {text!r}")
    try:
        val = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        val = raw
    return key.split("."), val


def config_names() -> list[str]:
    """The config names in ``sweeps/`` (file stems), sorted."""
    return sorted(p.stem for p in SWEEPS_DIR.glob("*.toml"))


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A path, or a config name in ``sweeps/`` (``muscle8_walk`` -> sweeps/muscle8_walk.toml).
    Not found: a :class:`ConfigError` naming the nearest config names."""
    p = Path(name_or_path)
    cands = [p, SWEEPS_DIR / p, SWEEPS_DIR / f"{p}.toml"]
    for c in cands:
        if c.is_file():
            return c
    names = config_names()
    stem = p.name[:-5] if p.name.endswith(".toml") else p.name
    close = difflib.get_close_matches(stem, names, n=3, cutoff=0.5)
    hint = f"did you mean {', '.join(close)}? " if close else ""
    raise ConfigError(f"config not found: {name_or_path} (not a file, nor a name in {SWEEPS_DIR}); "
                      f"{hint}--list shows all {len(names)} configs")


def _read_chain(path: str | Path, seen: tuple[Path, ...] = (), base: str | None = None
                ) -> list[tuple[Path, dict]]:
    """The file at ``path`` and its ``extends`` ancestors, root first: [(path, table), ...]
    (each table without its ``extends`` key); ``base`` replaces the file's own ``extends``."""
    p = resolve_config_path(path)
    key = p.resolve()
    if key in seen:
        chain = " -> ".join(str(x) for x in seen + (key,))
        raise ConfigError(f"{p}: extends cycle: {chain}")
    try:
        given = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: invalid TOML: {e}") from None
    parent = given.pop("extends", None)
    if base is not None:
        parent = base
    if parent is None:
        return [(p, given)]
    if not isinstance(parent, str) or not parent:
        raise ConfigError(f"{p}: extends must be a config name or path, got {parent!r}")
    local = [c for c in (p.parent / parent, p.parent / f"{parent}.toml") if c.is_file()]
    try:
        target = local[0] if local else resolve_config_path(parent)
    except ConfigError as e:
        raise ConfigError(f"{p}: extends {parent!r}: {e}") from None
    return _read_chain(target, seen + (key,)) + [(p, given)]


def config_lineage(name_or_path: str | Path) -> list[str]:
    """Names of a config and its ``extends`` ancestors, the config first
    (``human_fog`` -> ["human_fog", "human_walk_cpg", "human_walk"])."""
    return [p.stem for p, _ in reversed(_read_chain(name_or_path))]


def _set_dotted(cfg: dict, keys: list[str], val: Any, label: str) -> None:
    """Validate and set ``keys`` (a dotted path) to ``val`` in the resolved dict ``cfg``; a key
    inside an open table merges into it (the table's other keys stay)."""
    n = next((k for k in range(1, len(keys)) if ".".join(keys[:k]) in OPEN_TABLES), None)
    if n is not None:           # a key inside an open table: merge, keep the table's other keys
        table = copy.deepcopy(functools.reduce(lambda d, k: d[k], keys[:n], cfg))
        cur = table
        for k in keys[n:-1]:
            if not isinstance(cur.get(k), dict):
                cur[k] = {}
            cur = cur[k]
        cur[keys[-1]] = val
        keys, val = keys[:n], table
    nested: dict = {}
    cur = nested
    for k in keys[:-1]:
        cur = cur.setdefault(k, {})
    cur[keys[-1]] = val
    try:
        _walk(DEFAULTS, nested, "", cfg)
    except ConfigError as e:
        raise ConfigError(f"{label}: {e}") from None


def load_config(path: str | Path | None = None, overrides: list[str] | tuple = (),
                base: str | Path | None = None) -> Config:
    """Defaults <- TOML file (optional; its ``extends`` parents first) <- ``key=value``
    overrides, validated, as a :class:`Config`. ``base`` (a config name or path) replaces the
    file's ``extends``: an experiment written over one gait (``human_fog`` extends
    ``human_walk_cpg``) runs over another (``python -m mjxgait.thesis --gait``)."""
    cfg = copy.deepcopy(DEFAULTS)
    if path is not None:
        chain = _read_chain(path, base=None if base is None else str(base))
        for p, given in chain:
            try:
                _walk(DEFAULTS, given, "", cfg)
            except ConfigError as e:
                raise ConfigError(f"{p}: {e}") from None
        leaf, given = chain[-1]
        cfg["name"] = given.get("name", leaf.stem)
    for text in overrides:
        keys, val = parse_override(text)
        _set_dotted(cfg, keys, val, f"--set {text}")
    _check_skip(cfg)
    _check_open(cfg)
    return _build(cfg)


def _check_open(cfg: dict) -> None:
    for k, v in cfg["objective"]["weights"].items():      # open table, but every value a weight
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"objective.weights.{k} must be a finite number, got {v!r}")


def _check_skip(cfg: dict) -> None:
    """The scored window (after ``objective.skip_s``) must keep at least a quarter of the
    run (``muscle8_walk``'s 2-s skip leaves nothing of a 2-s run): a larger skip is clamped
    to a quarter of ``duration_s``, with a :class:`ConfigWarning`."""
    o, dur = cfg["objective"], cfg["duration_s"]
    if o["skip_s"] > 0.75 * dur:
        new = 0.25 * dur
        warnings.warn(f"objective.skip_s = {o['skip_s']} s leaves less than a quarter of the "
                      f"{dur}-s run to score; using skip_s = {new} s", ConfigWarning, stacklevel=3)
        o["skip_s"] = new


# -- the typed, resolved config ---------------------------------------------------------------
# One frozen dataclass per section of DEFAULTS (same keys; tests/test_config.py keeps them equal).
# Values are DEFAULTS' types with lists as tuples and open tables as FrozenTable.

class FrozenTable(Mapping):
    """A read-only mapping (an open table: ``controller.options``, ``mlr.schedules``,
    ``objective.weights``); nested lists are tuples, nested tables FrozenTables. Equal to a
    dict with the same items; hashable when its values are."""

    __slots__ = ("_d",)

    def __init__(self, items: Mapping[str, Any] = ()):
        object.__setattr__(self, "_d", {k: _freeze(v) for k, v in dict(items).items()})

    def __getitem__(self, key: str) -> Any:
        return self._d[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._d.items())))

    def __setattr__(self, name, value):
        raise AttributeError("FrozenTable is read-only")

    def __reduce__(self):
        return FrozenTable, (self._d,)

    def __repr__(self) -> str:
        return f"FrozenTable({self._d!r})"


def _freeze(v: Any) -> Any:
    if isinstance(v, Mapping):
        return v if isinstance(v, FrozenTable) else FrozenTable(v)
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


def _thaw(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {k: _thaw(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_thaw(x) for x in v]
    return v


class _Section:
    """Shared by the section dataclasses: ``to_dict()``, the plain (TOML/JSON) values."""

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (v.to_dict() if isinstance(v := getattr(self, f.name), _Section) else _thaw(v))
                for f in dataclasses.fields(self)}


@dataclasses.dataclass(frozen=True)
class SimSection(_Section):
    """``[sim]``: time steps [s], start state, fall criteria, batching (see DEFAULTS)."""
    control_dt: float
    record_dt: float
    timestep: float
    iterations: int
    ls_iterations: int
    fall_height: float
    max_trunk_lean: float
    init_speed: float
    init_pose: str
    chunk: int
    unroll: int
    slope_deg: float
    push_force: float
    push_duration_s: float
    push_start_s: float
    push_interval_s: float
    push_offset: tuple[float, ...]
    init_state: str
    scone_measure: str


@dataclasses.dataclass(frozen=True)
class MuscleSection(_Section):
    """``[muscle]``: muscle model, which muscles use it, tendon strain at F_max, fibre damping."""
    model: str
    muscles: tuple[str, ...]
    tendon_strain: float
    fiber_damping: float


@dataclasses.dataclass(frozen=True)
class HarnessSection(_Section):
    """``[harness]``: the supportive harness (§3.3.2.1); stiffness [N/m], lengths [m]."""
    enabled: bool
    k: float
    rest_length: float
    anchor_height: float
    damping: float
    window_s: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class ControllerSection(_Section):
    """``[controller]``: architecture, fixed/freed parameter names, options (open table)."""
    arch: str
    fixed: tuple[str, ...]
    free: tuple[str, ...]
    options: FrozenTable


@dataclasses.dataclass(frozen=True)
class MLRSection(_Section):
    """``[mlr]``: constant sigma_s (> 0 replaces the schedule) and schedules (open table)."""
    sigma_s: float
    schedules: FrozenTable


@dataclasses.dataclass(frozen=True)
class ObjectiveSection(_Section):
    """``[objective]``: term weights (open table) and the scoring settings."""
    weights: FrozenTable
    signals: str
    period_min: float
    period_max: float
    n_periods: int
    n_shifts: int
    skip_s: float
    target_speed: float
    target_foot_load: float
    speed_band: tuple[float, ...]
    grf_threshold: float
    trunk_target: float
    robust_starts: int
    robust_speed: float
    robust_reduce: str


@dataclasses.dataclass(frozen=True)
class FidelitySection(_Section):
    """``[optimizer.fidelity]``: stage end times [s] and keep fractions (off when empty)."""
    stages_s: tuple[float, ...]
    keep: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class OptimizerSection(_Section):
    """``[optimizer]``: CMA-ES, restarts, devices, checkpoints, refinement, fidelity."""
    strategy: str
    population: int
    generations: int
    sigma_init: float
    bounds: str
    restarts: int
    devices: int
    checkpoint_every: int
    init: str
    refine_steps: int
    refine_lr: float
    refine_clip: float
    refine_duration_s: float
    refine_perturb: int
    refine_perturb_scale: float
    max_wall_s: float
    fidelity: FidelitySection


@dataclasses.dataclass(frozen=True)
class OutputSection(_Section):
    """``[output]``: figures and video of the report."""
    figures: bool
    video: bool
    video_fps: int


@dataclasses.dataclass(frozen=True)
class Config(_Section):
    """A resolved, validated config (:func:`load_config`). Immutable: derive copies with
    :meth:`with_`."""
    name: str
    seed: int
    duration_s: float
    model: str
    sim: SimSection
    muscle: MuscleSection
    harness: HarnessSection
    controller: ControllerSection
    mlr: MLRSection
    objective: ObjectiveSection
    optimizer: OptimizerSection
    output: OutputSection

    def with_(self, changes: Mapping[str, Any] | None = None, /, **kw: Any) -> Config:
        """A copy with ``changes`` (dotted keys, e.g. ``{"objective.skip_s": 0.1}``) and
        ``kw`` (top-level keys, e.g. ``duration_s=1.0``) applied and validated like ``--set``
        (a key inside an open table merges into it). Unlike :func:`load_config` it does not
        clamp ``objective.skip_s`` to the new duration: a derived copy keeps what it is not
        told to change."""
        d = self.to_dict()
        for key, val in {**(changes or {}), **kw}.items():
            _set_dotted(d, key.split("."), _thaw(val), f"with_({key}=...)")
        _check_open(d)
        return _build(d)


_SECTIONS: dict[str, type] = {"sim": SimSection, "muscle": MuscleSection, "harness": HarnessSection, "controller": ControllerSection,
                              "mlr": MLRSection, "objective": ObjectiveSection,
                              "optimizer": OptimizerSection, "output": OutputSection,
                              "optimizer.fidelity": FidelitySection}


def _build(d: dict, cls: type = Config, prefix: str = "") -> Any:
    """The validated dict ``d`` -> the dataclass ``cls`` (sections recursively)."""
    kw = {}
    for k, v in d.items():
        sub = _SECTIONS.get(prefix + k)
        kw[k] = _build(v, sub, f"{prefix}{k}.") if sub is not None else _freeze(v)
    return cls(**kw)


def to_toml(cfg: Config) -> str:
    """Serialise a resolved config (for the run folder): every key, no ``extends``;
    ``load_config`` of the text gives an equal :class:`Config`."""
    def fmt(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, float):
            return repr(v)
        if isinstance(v, list):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f'"{k}" = {fmt(x)}' for k, x in v.items()) + "}"
        return str(v)

    lines, tables = [], []
    for k, v in cfg.to_dict().items():
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {fmt(v)}")
    for k, v in tables:
        lines.append(f"\n[{k}]")
        for kk, vv in v.items():
            lines.append(f'"{kk}" = {fmt(vv)}' if "." in kk else f"{kk} = {fmt(vv)}")
    return "\n".join(lines) + "\n"
