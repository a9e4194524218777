"""Errors a user can cause, each carrying the exit code the CLI ends with (one line, no traceback)."""

from __future__ import annotations

EXIT_RUNTIME = 1
EXIT_USAGE = 2
EXIT_BUNDLE = 3


class UserError(Exception):
    """A failure caused by the user's input: printed as one line on stderr, then exit with `exit_code`."""

    exit_code = EXIT_RUNTIME


class UsageError(UserError):
    """Bad arguments or unreadable input text."""

    exit_code = EXIT_USAGE


class InputFileError(UserError):
    """An input file (OSM extract, dataset folder) is missing or not what it claims to be."""

    exit_code = EXIT_USAGE


class BundleError(UserError):
    """A bundle that is missing, corrupt or of an unsupported version."""

    exit_code = EXIT_BUNDLE


class MissingExtraError(UserError):
    """A build verb needs an optional extra that is not installed."""

    exit_code = EXIT_USAGE
