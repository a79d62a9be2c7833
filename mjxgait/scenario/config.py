"""Declarative sweep/simulation configs: TOML files in ``sweeps/`` over the embedded
defaults, ``--set key=value`` overrides, strict validation.

Every key that may appear is declared once, with its default, rules and doc, in
:mod:`mjxgait.core.schema` (:data:`DEFAULTS` is derived from it); an unknown key, a wrong type or a bad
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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mjxgait.core import schema
from mjxgait.core.errors import ConfigError, ConfigWarning  # noqa: F401  (re-exported)
from mjxgait.core.resources import sweeps_dir
from mjxgait.core.schema_base import freeze, thaw

SWEEPS_DIR = sweeps_dir()       # the package's copy in a wheel, else the repository's sweeps/


def registry_names(module: str, table: str) -> tuple[str, ...]:
    """The keys of the registry dict ``table`` of ``mjxgait.<module>`` (e.g. ``spinal.registry``,
    ``REGISTRY``), read from that file's source (``ast``: an assignment of a dict literal with
    string keys), so that validating a config imports neither jax nor mujoco (the CLIs check
    their input before those imports; tests keep this equal to the imported registries).
    Falls back to importing the module if the source cannot be read."""
    import ast
    import importlib
    src = Path(__file__).resolve().parents[1].joinpath(*module.split(".")).with_suffix(".py")
    try:
        for node in ast.parse(src.read_text()).body:
            target = node.target if isinstance(node, ast.AnnAssign) else (
                node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None)
            if getattr(target, "id", None) == table and isinstance(node.value, ast.Dict):
                return tuple(k.value for k in node.value.keys)
    except (OSError, SyntaxError, AttributeError):
        pass
    return tuple(getattr(importlib.import_module(f"mjxgait.{module}"), table))


def _arch_names() -> tuple[str, ...]:
    """The architectures: the keys of :data:`mjxgait.spinal.registry.REGISTRY`."""
    return registry_names("spinal.registry", "REGISTRY")


ARCH_NAMES: tuple[str, ...] = _arch_names()
#: the muscle models: the keys of :data:`mjxgait.body.muscle.MUSCLE_MODELS`
MUSCLE_MODEL_NAMES: tuple[str, ...] = registry_names("body.muscle", "MUSCLE_MODELS")


# Derived from the schema (mjxgait.core.schema), with the registry's architectures as the
# choices of controller.arch: the defaults dict (`sweeps/default.toml` holds the same values,
# a test keeps them equal), the open tables and the rules of each key.
DEFAULTS: dict[str, Any] = schema.defaults()
OPEN_TABLES: set[str] = schema.open_tables()
RULES: dict[str, tuple] = schema.rules()
RULES["controller.arch"] = (ARCH_NAMES, False, (None, None))
RULES["muscle.model"] = (MUSCLE_MODEL_NAMES, False, (None, None))
CHOICES = {k: c for k, (c, _, _) in RULES.items() if c is not None}
POSITIVE = {k for k, (_, pos, _) in RULES.items() if pos}
RANGES = {k: r for k, (_, _, r) in RULES.items() if r != (None, None)}


def _walk(defaults: dict, given: dict, prefix: str, out: dict) -> None:
    for key, val in given.items():
        dotted = f"{prefix}{key}"
        if key not in defaults:
            raise ConfigError(f"unknown config key {dotted!r}{_suggest(dotted, val)}")
        ref = defaults[key]
        if isinstance(ref, dict) and dotted not in OPEN_TABLES:
            if not isinstance(val, dict):
                raise ConfigError(f"config key {dotted!r} must be a table")
            _walk(ref, val, dotted + ".", out[key])
        else:
            out[key] = _coerce(dotted, ref, val)


def known_keys(tree: dict | None = None, prefix: str = "") -> list[str]:
    """Every dotted key a config may set: the sections, their keys and sub-tables (an open
    table counts as one key)."""
    out = []
    for k, v in (DEFAULTS if tree is None else tree).items():
        out.append(prefix + k)
        if isinstance(v, dict) and prefix + k not in OPEN_TABLES:
            out += known_keys(v, f"{prefix}{k}.")
    return out


def _suggest(dotted: str, val: Any) -> str:
    """`` (did you mean 'a.b'?)`` for an unknown key: a key of the same name in another
    section (``sim.duration_s`` -> ``duration_s``, ``simm.push_duration_s`` ->
    ``sim.push_duration_s``), else the known dotted key nearest to the full key given
    (``optimizer.populaton`` -> ``optimizer.population``); with neither, the keys of the
    section given (``sim.bogus``); '' for an unknown top-level key with no near name."""
    while isinstance(val, dict) and len(val) == 1:     # --set a.b.c=1 reaches here as a={b: {c: 1}}
        (k, val), = val.items()
        dotted += f".{k}"
    known = known_keys()
    leaf = dotted.rsplit(".", 1)[-1]
    near = sorted((k for k in known if k.rsplit(".", 1)[-1] == leaf and k != dotted),
                  key=lambda k: -difflib.SequenceMatcher(None, dotted, k).ratio())[:2]
    near = near or difflib.get_close_matches(dotted, [k for k in known if not dotted.startswith(k + ".")],
                                             n=1, cutoff=0.6)
    if near:
        return f" (did you mean {' or '.join(repr(k) for k in near)}?)"
    section, _, _ = dotted.rpartition(".")
    table = functools.reduce(lambda d, k: d.get(k, {}) if isinstance(d, dict) else {}, section.split("."), DEFAULTS)
    if section and isinstance(table, dict) and table and section not in OPEN_TABLES:
        return f" ({section!r} has: {', '.join(table)})"
    return ""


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
    if dotted in RULES:
        try:
            schema.check_value(dotted, val, *RULES[dotted])
        except ValueError as e:
            raise ConfigError(str(e)) from None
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
# The sections of mjxgait.core.schema; values are DEFAULTS' types with lists as tuples and
# open tables as FrozenTable.

@dataclasses.dataclass(frozen=True)
class Config(schema.ConfigSchema):
    """A resolved, validated config (:func:`load_config`): the fields of
    :class:`~mjxgait.core.schema.ConfigSchema`. Immutable: derive copies with :meth:`with_`."""

    def with_(self, changes: Mapping[str, Any] | None = None, /, **kw: Any) -> Config:
        """A copy with ``changes`` (dotted keys, e.g. ``{"objective.skip_s": 0.1}``) and
        ``kw`` (top-level keys, e.g. ``duration_s=1.0``) applied and validated like ``--set``
        (a key inside an open table merges into it). Unlike :func:`load_config` it does not
        clamp ``objective.skip_s`` to the new duration: a derived copy keeps what it is not
        told to change."""
        d = self.to_dict()
        for key, val in {**(changes or {}), **kw}.items():
            _set_dotted(d, key.split("."), thaw(val), f"with_({key}=...)")
        _check_open(d)
        return _build(d)


def _build(d: dict, cls: type = Config, prefix: str = "") -> Any:
    """The validated dict ``d`` -> the dataclass ``cls`` (sections recursively); a section's
    own checks (e.g. ``harness.window_s``) raise ConfigError naming the section."""
    kw = {}
    for f in dataclasses.fields(cls):
        sub = f.metadata.get("section")
        kw[f.name] = _build(d[f.name], sub, f"{prefix}{f.name}.") if sub is not None else freeze(d[f.name])
    try:
        return cls(**kw)
    except ValueError as e:
        raise ConfigError(f"{prefix.rstrip('.')}: {e}" if prefix else str(e)) from None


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
