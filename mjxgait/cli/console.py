"""What the command-line mains show a person: parsers whose usage names the command as it was
run (``mjxgait-simulate`` as a console script, else ``python -m mjxgait.simulate``) and whose
``--help`` carries no Sphinx markup, and a stderr that turns progress-bar redraws into one
line per step when it is not a terminal (logs, pipes, CI). Imports nothing heavy."""
from __future__ import annotations

import argparse
import contextlib
import re
import sys
from pathlib import Path

_ROLE = re.compile(r":(?:func|mod|class|meth|data|attr|obj|exc):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")


def plain(text: str) -> str:
    """Docstring text -> plain text: ``:func:`a.b``` -> ``a.b`` (``~a.b`` -> ``b``), double
    back-ticks dropped."""
    if not text:
        return text

    def role(m):
        name = m.group(1)
        return name.rsplit(".", 1)[-1] if m.group(0).split("`")[1].startswith("~") else name
    return _LITERAL.sub(r"\1", _ROLE.sub(role, text))


class PlainFormatter(argparse.RawDescriptionHelpFormatter):
    """Help formatter: descriptions keep their line breaks, markup is removed everywhere."""

    def _format_text(self, text):
        return super()._format_text(plain(text))

    def _expand_help(self, action):
        return plain(super()._expand_help(action))


def prog_name(command: str) -> str:
    """``mjxgait-<command>`` when this process runs as that console script, else
    ``python -m mjxgait.<command>``."""
    script = Path(sys.argv[0] if sys.argv else "").name
    return script if script == f"mjxgait-{command}" else f"python -m mjxgait.{command}"


def make_parser(command: str, doc: str, *, paragraph: int = 1) -> argparse.ArgumentParser:
    """The parser of ``mjxgait.<command>``: its description is paragraph ``paragraph`` of the
    module docstring ``doc`` (paragraph 0 is the usage line the parser writes itself)."""
    parts = doc.split("\n\n")
    text = parts[min(paragraph, len(parts) - 1)].strip()
    return argparse.ArgumentParser(prog=prog_name(command), description=text, formatter_class=PlainFormatter)


class LineStream:
    """A text stream over ``inner`` that writes carriage-return redraws (tqdm's progress bar)
    as whole lines: the last redraw of each step (its ``n/total`` counter) becomes one line,
    blank redraws (a bar clearing itself) are dropped, other text passes unchanged."""

    _COUNT = re.compile(r"\b(\d+)/(\d+|\?)")

    def __init__(self, inner):
        self.inner = inner
        self.pending = None          # latest redraw, not yet written

    def _key(self, text):
        m = self._COUNT.search(text)
        return text[:m.end()] if m else text            # the bar up to its n/total counter

    def _flush_pending(self):
        if self.pending is not None:
            self.inner.write(self.pending + "\n")
            self.pending = None

    def _redraw(self, text: str) -> None:
        line = text.rstrip()
        if not line:                                    # a bar clearing itself
            return
        if self.pending is not None and self._key(line) != self._key(self.pending):
            self._flush_pending()
        self.pending = line

    def write(self, s: str) -> int:
        redraw = None                                   # text after a carriage return
        for tok in re.split(r"(\r|\n)", s):
            if tok == "\r":
                if redraw is not None:
                    self._redraw(redraw)
                redraw = ""
            elif tok == "\n":
                if redraw is not None:
                    self._redraw(redraw)
                    redraw = None
                if self.pending is not None:
                    self._flush_pending()               # the newline ends the bar's line
                else:
                    self.inner.write("\n")
            elif redraw is not None:
                redraw += tok
            elif tok:
                self._flush_pending()
                self.inner.write(tok)
        if redraw is not None:
            self._redraw(redraw)
        return len(s)

    def flush(self):
        self.inner.flush()

    def close_step(self):
        """Write the last pending redraw (end of the command)."""
        self._flush_pending()
        self.inner.flush()

    def isatty(self):
        return False

    def __getattr__(self, name):
        return getattr(self.inner, name)


@contextlib.contextmanager
def line_progress():
    """Within the block, if stderr is not a terminal, progress redraws on stderr become one
    line per step (:class:`LineStream`); a terminal keeps its live bar."""
    err = sys.stderr
    isatty = getattr(err, "isatty", None)
    if isatty is not None and isatty():
        yield
        return
    stream = LineStream(err)
    sys.stderr = stream
    try:
        yield
    finally:
        stream.close_step()
        if sys.stderr is stream:
            sys.stderr = err
