"""``mjxgait.run_simulation``: ``python -m mjxgait.simulate`` as one call. Evaluates one
parameter set in full (:func:`mjxgait.output.report.evaluate_one`) and, with an ``out``
folder, writes summary.json, trajectory.npz, figures, a video and (``format="opensim"``) the
OpenSim files of :func:`mjxgait.output.export.export_run`."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjxgait.cli.common import params_point, resolve_config, use_compile_cache


class SimulationResult(NamedTuple):
    """``theta (n_free,)``: the simulated free vector; ``params_source``: where it came from
    (a file, or ``"controller defaults"``); ``summary``: summary.json's content (``verdict``
    included); ``evaluation``: the :func:`~mjxgait.output.report.evaluate_one` dict (the
    trajectory, metrics, terms, gait measures); ``files``: OpenSim files written; ``out``: the
    run folder or None."""

    theta: np.ndarray
    params_source: str
    summary: dict
    evaluation: dict
    files: tuple
    out: Path | None


def run_simulation(config, out=None, *, params=None, strict: bool = False, sets=(), progress: bool = True,
                   figures: bool = True, video: bool = True, format: str = "mjxgait", say=None,
                   cache: bool = True, **over) -> SimulationResult:
    """Simulate ``config`` (a Config, a config name or TOML path; ``sets`` / ``over`` as in
    :func:`mjxgait.cli.api.sweep.run_sweep`) with the parameters of ``params`` (a JSON or
    SCONE .par file; default the config's shipped file, else the controller defaults;
    ``strict``: a file lacking a free parameter is an error). ``out``: the run folder (None:
    no files; the summary is made in a temporary folder, without figures and video);
    ``figures`` / ``video``: when the config's ``output.*`` has them on; ``format="opensim"``
    adds the OpenSim files (of the run's own model). ``progress`` / ``say``: the ``[mjxgait]``
    lines. ``cache``: compile through the persistent compilation cache the commands use
    (:func:`mjxgait.cli.common.use_compile_cache`: ``~/.cache/mjxgait/jax``, or the folder
    you set in ``JAX_COMPILATION_CACHE_DIR`` / jax's ``jax_compilation_cache_dir``), so what
    one run compiled the next one reuses; False changes no process setting (a cache you set
    up yourself is still used)."""
    if cache:
        use_compile_cache()
    from mjxgait.cli.program_cache import rollout_compiler
    from mjxgait.cli.progress import Progress
    from mjxgait.cli.provenance import provenance
    from mjxgait.output.report import evaluate_one, write_outputs
    from mjxgait.scenario.experiment import build_experiment
    cfg = resolve_config(config, sets, over)
    say = say or Progress(quiet=not progress)
    ex = build_experiment(cfg)
    theta, source = params_point(ex.spec, ex.shipped_params_path(), None if params is None else Path(params),
                                 strict=strict)
    say(f"{cfg.name}: {cfg.controller.arch} controller, parameters from {source}, "
        f"{cfg.duration_s:g} s -> {out if out is not None else '(no run folder)'}")
    t0 = time.perf_counter()
    ev = evaluate_one(ex, theta, say=say, compile_step=rollout_compiler(ex, say))

    def write(folder, figs, vid):
        return write_outputs(ex, ev, folder, figures=figs, video=vid, say=say,
                             extra={"params_source": source, "wall_s": time.perf_counter() - t0,
                                    **provenance(cfg.seed)})
    files: tuple = ()
    if out is None:
        with tempfile.TemporaryDirectory(prefix="mjxgait-simulate-") as tmp:
            summary = write(Path(tmp), False, False)
    else:
        out = Path(out)
        summary = write(out, cfg.output.figures and figures, cfg.output.video and video)
        if format == "opensim":
            from mjxgait.output.export import export_run
            files = tuple(export_run(out))
            say(f"OpenSim files: {', '.join(p.name for p in files)}")
    return SimulationResult(np.asarray(theta), source, summary, ev, files, out)
