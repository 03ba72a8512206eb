"""The exceptions nrp raises on purpose.

Every problem with the user's input becomes one :class:`NRPInputError` whose message
names the problem *and* the fix. The CLI prints it as ``error: <message>`` and exits 2;
the Blender add-on shows it as an operator report.
"""


class NRPError(Exception):
    """Base class of nrp's own exceptions."""


class NRPInputError(NRPError, ValueError):
    """Bad input: the message says what is wrong and how to fix it."""


class NRPCancelled(NRPError):
    """The user (or a caller's progress callback) cancelled a running job."""


class NRPOutputError(NRPInputError, OSError):
    """An output path that cannot be written (read-only folder, a file where a folder
    should be, a system folder). An :class:`NRPInputError` for the CLI and the add-on,
    and still an :class:`OSError` for callers that treat a failed write as optional
    (the cache)."""
