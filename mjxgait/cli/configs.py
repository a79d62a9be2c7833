"""``--list``: the configs in ``sweeps/`` as a table (name, controller, simulated seconds,
which shipped parameter file ``simulate`` starts from, the first sentence of the file's
header comment). Reads the TOML files only (no jax, no mujoco)."""
from __future__ import annotations

import re
from pathlib import Path


def _header(path: Path, width: int) -> str:
    """First sentence of the comment block at the top of a config file, cut to ``width``."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    text = " ".join(lines)
    text = re.split(r"(?<=[a-z0-9)])\.\s+(?=[A-Z])", text, maxsplit=1)[0].rstrip(".")
    return text if len(text) <= width else text[:width - 3].rstrip() + "..."


def config_rows() -> list[dict]:
    """One dict per config in ``sweeps/``: name, arch, duration_s, params (the name of the
    shipped parameter file in sweeps/params/ that ``simulate`` uses by default: the config's
    own, else its nearest ``extends`` ancestor's; None without one), about; a config that
    does not load says why in ``about``."""
    from mjxgait.core.errors import ConfigError
    from mjxgait.scenario.config import SWEEPS_DIR, config_lineage, config_names, load_config
    import warnings
    rows = []
    for name in config_names():
        path = SWEEPS_DIR / f"{name}.toml"
        row = {"name": name, "arch": "?", "duration_s": None, "params": None, "about": ""}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cfg = load_config(path)
            shipped = [n for n in config_lineage(path) if (SWEEPS_DIR / "params" / f"{n}.json").is_file()]
            row.update(arch=cfg.controller.arch, duration_s=cfg.duration_s, about=_header(path, 64),
                       params=shipped[0] if shipped else None)
        except (ConfigError, OSError) as e:
            row["about"] = f"(does not load: {e})"
        rows.append(row)
    return rows


def config_table() -> str:
    """The ``--list`` text."""
    from mjxgait.scenario.config import SWEEPS_DIR
    rows = config_rows()
    w = max([len(r["name"]) for r in rows] + [6])
    out = [f"configs in {SWEEPS_DIR} (give the name as CONFIG; params: the shipped parameter "
           f"file simulate starts from, sweeps/params/<params>.json):",
           f"  {'name':<{w}}  {'controller':<14} {'length':>6}  {'params':<{w}}  about"]
    for r in rows:
        dur = f"{r['duration_s']:g} s" if r["duration_s"] is not None else "?"
        out.append(f"  {r['name']:<{w}}  {r['arch']:<14} {dur:>6}  {r['params'] or '-':<{w}}  {r['about']}")
    return "\n".join(out)
