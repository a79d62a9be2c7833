"""mjxgait: batched, differentiable neuro-musculoskeletal gait simulation in JAX on MuJoCo MJX.

The subpackages are layers; each imports only from the ones listed before it:

- :mod:`mjxgait.core`: types and names, the parameter vector (``ParamSpec``), resources, errors;
- :mod:`mjxgait.body`: the MJX musculoskeletal model, sensors, harness, the batched rollout;
- :mod:`mjxgait.spinal`: neurons, CPGs, MLR drive, reflexes, the controllers and their registry;
- :mod:`mjxgait.analysis`: reference, scores, gait events and measures, objectives, rhythm;
- :mod:`mjxgait.search`: CMA-ES, gradient refinement, multi-fidelity, sharding;
- :mod:`mjxgait.scenario`: TOML configs and their assembly into an ``Experiment``;
- :mod:`mjxgait.output`: reports, figures, videos, OpenSim export;
- :mod:`mjxgait.benchmarks` and :mod:`mjxgait.cli`: the benchmark kernels and the command shells
  (``python -m mjxgait.sweep|simulate|bench|export``).

Importing the package changes no environment variable and selects no backend; the names
below are imported on first use (``import mjxgait.analysis.gait`` loads neither evosax nor
flax). The command-line mains set the compilation cache, the CPU scheduler flag and
``MUJOCO_GL`` (:func:`mjxgait.cli.common.setup_jax_env`); a call of ``run_sweep``,
``run_simulation``, ``run_sensitivity`` or ``run_portfolio`` sets the same compilation
cache and scheduler flag (:func:`mjxgait.cli.common.use_compile_cache`, a folder or flag the
user set wins) unless it is given ``cache=False``.
"""
from __future__ import annotations

import importlib as _importlib

from mjxgait.core.version import __version__  # noqa: E402


_LAZY = {
    "core.types": ("JOINT_NAMES", "MUSCLE_NAMES", "MUSCLES_PER_LEG", "N_JOINTS", "N_MUSCLES",
                   "Sensors", "Trajectory"),
    "core.params": ("Param", "ParamError", "ParamSpec"),
    "core.errors": ("ConfigError",),
    "scenario.config": ("Config", "load_config"),
    "core.schema": ("HarnessConfig",),
    "body.model": ("GaitModel", "load_model", "muscle_power", "sensors"),
    "body.harness": ("apply_harness",),
    "body.sim": ("Metrics", "RolloutResult", "SimConfig", "rollout", "rollout_batch"),
    "body.muscle": ("MUSCLE_MODELS", "MuscleParams", "make_muscle_model"),
    "body.metabolics": ("bhargava2004",),
    "spinal.openloop": ("OpenLoopController",),
    "spinal.reflex": ("ReflexController",),
    "spinal.mlr": ("MLRConfig",),
    "analysis.reference": ("Reference", "load_default_reference"),
    "analysis.score": ("xcorr", "xcorr_smooth"),
    "analysis.gait.summary": ("summarise_gait",),
    "search.cmaes": ("CMAConfig",),
    "search.driver": ("run_cmaes",),
    "search.refine": ("refine",),
    "scenario.experiment": ("Experiment", "build_experiment"),
    "cli.api.sweep": ("run_sweep", "SweepResult"), "cli.api.simulation": ("run_simulation", "SimulationResult"), "cli.api.sensitivity": ("run_sensitivity", "SensitivityResult"),
    "cli.api.portfolio": ("run_portfolio", "PortfolioRun"),
    "output.thesis": ("run_thesis",),
    "output.thesis_report": ("thesis_markdown", "write_thesis", "thesis_figures"),
}
#: package name -> (module, its name there)
_RENAMED = {"evaluate_objectives": ("analysis.objectives", "evaluate"),
            "make_controller": ("spinal.registry", "make")}
_WHERE = {name: mod for mod, names in _LAZY.items() for name in names}
_WHERE.update({name: mod for name, (mod, _) in _RENAMED.items()})
__all__ = sorted(_WHERE) + ["__version__"]


_SUBPACKAGES = {"core", "body", "spinal", "analysis", "search", "scenario", "output", "benchmarks", "cli"}


def __getattr__(name: str):
    if name in _SUBPACKAGES:                     # mjxgait.analysis etc. after a bare `import mjxgait`
        return _importlib.import_module(f".{name}", __name__)
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'mjxgait' has no attribute {name!r}")
    value = getattr(_importlib.import_module(f".{mod}", __name__), _RENAMED.get(name, (mod, name))[1])
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
