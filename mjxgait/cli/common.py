"""Shared command-line plumbing: process settings, config arguments (``--list``), output
folder checks that create nothing before the work starts, and clear error exits. Imports
neither jax nor mujoco: every check here runs before those heavy imports."""
from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path

from mjxgait.cli.console import line_progress


def cache_dir() -> Path:
    """The persistent compilation cache of the CLIs and the Python API:
    ``$JAX_COMPILATION_CACHE_DIR``, else ``~/.cache/mjxgait/jax``."""
    return Path(os.environ.get("JAX_COMPILATION_CACHE_DIR") or Path.home() / ".cache" / "mjxgait" / "jax")


#: XLA's CPU scheduler setting that the mains and the API turn off (SPEC: MJX facts)
CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"


def _backend_started() -> bool:
    """True once jax's backends exist (``XLA_FLAGS`` is read then, a later change does
    nothing); False while jax is not imported or has not started one."""
    jax = sys.modules.get("jax")
    if jax is None:
        return False
    try:
        from jax._src import xla_bridge
        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):      # another jax: assume started, leave XLA_FLAGS alone
        return True


def use_compile_cache() -> Path | None:
    """The compile settings that the command-line mains and the Python API share (the one
    place that sets them; ``python -m mjxgait.<command>`` and ``mjxgait.run_*`` then use the
    same caches): the persistent compilation cache folder -- jax's cache of compiled XLA and
    the program cache of :mod:`mjxgait.cli.program_cache` -- in :func:`cache_dir`, and the CPU
    scheduler fix ``--xla_cpu_enable_concurrency_optimized_scheduler=false`` in ``XLA_FLAGS``
    (large CPU batches deadlock without it; added only while jax has started no backend,
    when XLA still reads it). A value the user already set wins: ``JAX_COMPILATION_CACHE_DIR``,
    jax's ``jax_compilation_cache_dir`` when jax is imported, a scheduler value of their own in
    ``XLA_FLAGS``; a cache the user turned off (``JAX_ENABLE_COMPILATION_CACHE=false`` or
    ``jax_enable_compilation_cache`` False) stays off. jax reads its environment when it is
    imported, so if jax is already imported (a notebook, a test) the folder is also set through
    ``jax.config``. Returns the cache folder in use, None when the cache is off."""
    if CPU_SCHEDULER_FLAG not in os.environ.get("XLA_FLAGS", "") and not _backend_started():
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" {CPU_SCHEDULER_FLAG}=false").strip()
    jax = sys.modules.get("jax")
    jax = jax if jax is not None and hasattr(jax, "config") else None
    off = os.environ.get("JAX_ENABLE_COMPILATION_CACHE", "").lower() in ("0", "false", "no", "off")
    if off or (jax is not None and not jax.config.jax_enable_compilation_cache):
        return None
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
    if jax is not None and jax.config.jax_compilation_cache_dir:      # the user's own folder
        return Path(jax.config.jax_compilation_cache_dir)
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(cache_dir()))
    if jax is not None:
        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))
    return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])


def setup_jax_env() -> None:
    """Process settings of the command-line mains (never done at ``import mjxgait``): the
    compile settings of :func:`use_compile_cache` (the persistent compilation cache, the CPU
    scheduler fix), headless rendering (``MUJOCO_GL=egl``, read when mujoco is first
    imported) and matplotlib's non-interactive backend. A value the user already set wins."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("MPLBACKEND", "Agg")
    use_compile_cache()


def add_config_args(ap: argparse.ArgumentParser, config_required: bool) -> None:
    """CONFIG (required unless ``--list``, see :func:`list_or_require_config`), ``--set``,
    ``--out`` and ``--list``."""
    ap.add_argument("config", nargs="?", default=None,
                    help="config name in sweeps/ or path to a TOML file"
                         + (" (required unless --list)" if config_required else " (default: the embedded default)"))
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config key, e.g. --set optimizer.population=64 (repeatable)")
    ap.add_argument("--out", type=Path, default=None, help="output folder")
    ap.add_argument("--list", action="store_true", help="list the configs in sweeps/ and exit")
    ap.set_defaults(_config_required=config_required)


def list_or_require_config(ap: argparse.ArgumentParser, args) -> bool:
    """True if ``--list`` was given (the list is printed on stdout); an argparse error if
    the command needs CONFIG and none was given."""
    if args.list:
        from mjxgait.cli.configs import config_table
        print(config_table())
        return True
    if args.config is None and getattr(args, "_config_required", False):
        ap.error("the following arguments are required: config (--list shows the configs)")
    return False


def check_out_dir(out: Path, *, allow_nonempty: bool = False, hint: str = "", create: bool = True) -> Path:
    """Refuse, before any long work, an ``--out`` that is an existing file, a non-empty
    folder (unless ``allow_nonempty``) or not writable. ``create``: make the folder now;
    else only check that it can be made (the command makes it when it writes), so that a
    command failing in between leaves no empty folder behind."""
    from mjxgait.core.errors import ConfigError
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is an existing file, not a folder")
    if out.is_dir() and not allow_nonempty and any(out.iterdir()):
        raise ConfigError(f"--out {out} is not empty ({', '.join(sorted(x.name for x in out.iterdir())[:4])}"
                          f"{' ...' if len(list(out.iterdir())) > 4 else ''}); {hint or 'choose another --out'}")
    if not create and not out.is_dir():
        parent = next((a for a in out.absolute().parents if a.exists()), None)
        if parent is None or not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise ConfigError(f"--out {out} is not writable ({parent} is not a writable folder)")
        return out
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".mjxgait-write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise ConfigError(f"--out {out} is not writable ({e.strerror or e})") from None
    return out


def check_params_file(path: Path | None) -> None:
    """A ``--params`` file that does not exist or is not JSON fails here, before any heavy
    import (its names and bounds are checked once the controller is built)."""
    if path is None:
        return
    from mjxgait.core.errors import ConfigError
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"parameter file not found: {path}")
    if path.suffix == ".par":            # SCONE .par: checked by mjxgait.core.par_file in load_params
        return
    try:
        json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ConfigError(f"parameter file {path} is not readable JSON ({e})") from None


def load_params(spec, path: Path, *, strict: bool = False):
    """Free vector from a named parameter file (:meth:`ParamSpec.load`). A free parameter the
    file lacks takes its default with a warning naming it; with ``strict`` it is an error."""
    if Path(path).suffix == ".par":      # SCONE's format: names checked, any missing one an error
        from mjxgait.core.par_file import load_par
        return load_par(spec, path)
    from mjxgait.core.errors import ConfigWarning
    from mjxgait.core.params import ParamError
    theta = spec.load(path)
    doc = json.loads(Path(path).read_text())
    values = doc.get("params", doc)
    missing = [n for n in spec.free_names if n not in values]
    if missing:
        msg = (f"parameter file {path} lacks {len(missing)} free parameter(s): "
               f"{', '.join(missing[:8])}{' ...' if len(missing) > 8 else ''}")
        if strict:
            raise ParamError(msg + " (--strict)")
        warnings.warn(msg + "; using their defaults", ConfigWarning, stacklevel=2)
    meta = doc.get("meta") if isinstance(doc.get("meta"), dict) else None
    if meta is not None:                 # a file written by a sweep: it records its versions
        from mjxgait.core.versions import drift
        line = drift(meta.get("versions"))
        if line is not None:
            warnings.warn(f"parameter file {path} {line}; its recorded numbers may not reproduce",
                          ConfigWarning, stacklevel=2)
    return theta


def resolve_config(config=None, sets=(), over=None):
    """The :class:`~mjxgait.scenario.config.Config` of the Python API's ``config`` argument:
    a Config (``sets``/``over`` applied with :meth:`Config.with_`), or a config name, TOML path
    or None (the embedded default) loaded with ``sets`` (``"key=value"`` strings, as ``--set``)
    and ``over`` (keyword overrides: dotted keys, or ``__`` for the dot, e.g.
    ``optimizer__population=8``), exactly as the command line's ``--set``."""
    from mjxgait.scenario.config import Config, load_config, parse_override
    over = {k.replace("__", "."): v for k, v in (over or {}).items()}
    if isinstance(config, Config):
        if not sets and not over:
            return config
        changes = {".".join(k): v for k, v in (parse_override(t) for t in sets)}
        return config.with_({**changes, **over})
    texts = list(sets) + [f"{k}={_toml_value(v)}" for k, v in over.items()]
    return load_config(config, texts)


def _toml_value(v) -> str:
    """A Python value as the TOML literal of an override (strings quoted, lists, tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def params_point(spec, shipped: Path, params: Path | None = None, *, strict: bool = False):
    """(free vector, source) of a run: the ``params`` file, else the config's ``shipped`` file
    if it exists, else the controller defaults (:func:`load_params` for the files)."""
    if params is not None:
        return load_params(spec, params, strict=strict), str(params)
    if shipped.is_file():
        return load_params(spec, shipped, strict=strict), str(shipped)
    return spec.defaults(free_only=True), "controller defaults"


def _warning_printer(original):
    from mjxgait.core.errors import ConfigWarning

    def show(message, category, *args, **kw):
        if issubclass(category, ConfigWarning):
            print(f"warning: {message}", file=sys.stderr, flush=True)
        else:
            original(message, category, *args, **kw)
    return show


def _user_errors() -> tuple:
    """The exceptions that are the user's input, not a bug: one ``error:`` line each.
    ``ParamError`` counts only once its module (which imports jax) is loaded."""
    from mjxgait.core.errors import ConfigError
    errs = [ConfigError, FileNotFoundError]
    params = sys.modules.get("mjxgait.core.params")
    if params is not None:
        errs.append(params.ParamError)
    return tuple(errs)


def run_main(fn, argv=None) -> int:
    """Run ``fn(argv)``; turn the expected user errors into one clear line and exit 2, print
    warnings as one ``warning:`` line, and Ctrl-C as one ``[mjxgait] interrupted`` line
    (exit 130). Off a terminal, progress bars print one line per step. Imports no jax
    itself, so ``fn`` checks its input and sets the process up before jax is loaded."""
    from mjxgait.core.errors import ConfigWarning
    try:
        try:
            with warnings.catch_warnings(), line_progress():
                warnings.simplefilter("always", ConfigWarning)
                warnings.showwarning = _warning_printer(warnings.showwarning)
                return fn(argv) or 0
        except BaseException as e:
            from mjxgait.search import distributed
            if not isinstance(e, SystemExit) and distributed.active():
                _end_distributed(e)           # one of several processes: exits here
            raise
    except KeyboardInterrupt as e:
        run_dir = getattr(e, "run_dir", None)      # set by the sweep once its folder exists
        hint = f"; continue with --resume {run_dir}" if run_dir is not None else ""
        print(f"[mjxgait] interrupted{hint}", file=sys.stderr)
        return 130
    except Exception as e:
        if not isinstance(e, _user_errors()):
            raise
        print(f"error: {e}", file=sys.stderr)
        return 2


def _end_distributed(e: BaseException):
    """One of several processes (:mod:`mjxgait.search.distributed`) failed: one ``error:`` line
    (with the resume hint once the run has a checkpoint), then exit at once, skipping the
    runtime's shutdown barrier, which would wait for processes that are gone (code 3 for a
    lost process, 2 for the user's input, 130 for Ctrl-C, 1 for a bug, after its traceback)."""
    import traceback
    from mjxgait.search import distributed
    run_dir = getattr(e, "run_dir", None)
    hint = f"; the last checkpoint stands: continue with --resume {run_dir}" if run_dir is not None else ""
    lost = distributed.lost_process_message(e)
    if lost is not None:
        msg, code = lost, 3
    elif isinstance(e, KeyboardInterrupt):
        msg, code = f"process {distributed.process_index()} interrupted", 130
    elif isinstance(e, _user_errors()):
        msg, code = str(e), 2
    else:
        traceback.print_exc()
        msg, code = f"process {distributed.process_index()} failed ({type(e).__name__}: {e})", 1
    print(f"error: {msg}{hint}", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(code)
