"""Exceptions shared by every part of spherofuse.

The command line maps them to exit statuses: :class:`InputError` -> 2 (bad input or usage, one line on
stderr, nothing written), any other :class:`SpherofuseError` -> 1 (a failure during the work).
"""


class SpherofuseError(Exception):
    """A failure during the work (exit status 1)."""

    exit_code = 1


class InputError(SpherofuseError, ValueError):
    """Bad input: the message names the field (key, file, line) and the allowed values (exit status 2)."""

    exit_code = 2


class SimulationUnstable(SpherofuseError):
    """The run went unstable; the message names the frame and the likely cause."""

    exit_code = 1
