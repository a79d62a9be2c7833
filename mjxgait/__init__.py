"""mjxgait: batched, differentiable neuro-musculoskeletal gait simulation in JAX on MuJoCo MJX.

Public API (see README): model loading and sensors (:mod:`mjxgait.model`), the spinal
network (:mod:`mjxgait.network`, :mod:`mjxgait.reflex`, :mod:`mjxgait.mlr`), the batched
rollout (:mod:`mjxgait.sim`), gait analysis and scores (:mod:`mjxgait.gait`,
:mod:`mjxgait.score`, :mod:`mjxgait.objectives`, :mod:`mjxgait.reference`), the optimiser
(:mod:`mjxgait.optimize`) and configs (:mod:`mjxgait.config`, :mod:`mjxgait.experiment`).
"""
import os as _os

_os.environ.setdefault("MUJOCO_GL", "egl")   # headless rendering; must precede `import mujoco`
from .cli import setup_jax_env as _setup_jax_env  # noqa: E402

_setup_jax_env()   # CPU scheduler fix + persistent compilation cache, before jax is imported

import contextlib as _contextlib  # noqa: E402
import io as _io  # noqa: E402

# MJX prints "Failed to import warp: ..." to stdout when warp-lang is absent; we use
# impl="jax" only, and the CLIs' stdout must stay clean (e.g. bench prints JSON lines).
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: E402,F401

from .types import (JOINT_NAMES, MUSCLE_NAMES, MUSCLES_PER_LEG, N_JOINTS, N_MUSCLES,  # noqa: E402
                    Sensors, Trajectory)
from .params import Param, ParamError, ParamSpec  # noqa: E402
from .config import ConfigError, load_config  # noqa: E402
from .model import GaitModel, HarnessConfig, apply_harness, load_model, muscle_power, sensors  # noqa: E402
from .sim import Metrics, RolloutResult, SimConfig, rollout, rollout_batch  # noqa: E402
from .openloop import OpenLoopController  # noqa: E402
from .network import make_controller  # noqa: E402
from .reflex import ReflexController  # noqa: E402
from .mlr import MLRConfig  # noqa: E402
from .reference import Reference, load_default_reference  # noqa: E402
from .score import xcorr, xcorr_smooth  # noqa: E402
from .objectives import evaluate as evaluate_objectives  # noqa: E402
from .gait import analyse_trajectory  # noqa: E402
from .optimize import CMAConfig, refine, run_cmaes  # noqa: E402
from .experiment import Experiment, build_experiment  # noqa: E402

__version__ = "0.1.0"
