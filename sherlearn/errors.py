"""sherlearn's exception tree. Messages say what was wrong and how to fix it."""

from __future__ import annotations

import json


class SherlearnError(Exception):
    """Base of every error sherlearn raises on purpose."""


class ConfigError(SherlearnError, ValueError):
    """A configuration value is invalid (the message names the field)."""


class InvalidActionError(SherlearnError, ValueError):
    """An action has the wrong shape or type at the environment's boundary."""


class SafetyBypassError(SherlearnError, RuntimeError):
    """Something tried to command a robot without going through the safety layer."""


class DatasetError(SherlearnError):
    """A dataset is missing, corrupt, or does not match what was asked."""


class RobotConnectionError(SherlearnError):
    """A robot backend could not be reached or stopped answering."""


class MissingDependencyError(SherlearnError, ImportError):
    """An optional package is needed; the message names the install command."""


class CheckpointError(SherlearnError):
    """A policy checkpoint is missing, unreadable, or does not match the environment's features."""


def parse_error(path: object, err: Exception) -> str:
    """One line for a YAML or JSON file that does not parse: ``FILE:LINE:COLUMN: what``.

    YAML's own message spans several lines (the context, the problem, a caret drawing);
    this keeps the position and the problem. ``err`` is a ``yaml.MarkedYAMLError`` or a
    ``json.JSONDecodeError`` (yaml's duck-typed, so this module does not import it)."""
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    if mark is not None:  # yaml: 0-based line and column
        what = getattr(err, "problem", None) or getattr(err, "context", None) or str(err)
        return f"{path}:{mark.line + 1}:{mark.column + 1}: {what}"
    if isinstance(err, json.JSONDecodeError):
        return f"{path}:{err.lineno}:{err.colno}: {err.msg}"
    return f"{path}: {' '.join(str(err).split())}"
