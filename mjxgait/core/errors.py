"""Errors and warnings every layer may raise; the CLIs turn them into one ``error:`` line."""
from __future__ import annotations


class ConfigError(ValueError):
    """A config file or override is invalid."""


class ConfigWarning(UserWarning):
    """A config was accepted with a correction (the CLIs print it as one ``warning:`` line)."""
