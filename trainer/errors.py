"""Errors the trainer's CLI turns into one line and exit code 2 (bad input, not a bug)."""

from __future__ import annotations


class TrainerInputError(ValueError):
    """Bad user input: the message says what was given and what is accepted."""


class ConfigError(TrainerInputError):
    """A config file that cannot be used (unknown key, wrong type, bad value)."""


class DataError(TrainerInputError):
    """No usable clips (empty folder, every clip unreadable or unmappable, bad cache)."""


class CheckpointError(TrainerInputError):
    """A checkpoint that cannot be read or does not fit the config."""
