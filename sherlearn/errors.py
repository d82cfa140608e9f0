"""sherlearn's exception tree. Messages say what was wrong and how to fix it."""

from __future__ import annotations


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
