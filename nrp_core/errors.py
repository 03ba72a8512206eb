"""The exceptions nrp raises on purpose.

Every problem with the user's input becomes one :class:`NRPInputError` whose message
names the problem *and* the fix. The CLI prints it as ``error: <message>`` and exits 2;
the Blender add-on shows it as an operator report.
"""

import warnings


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


class MeshRepairWarning(UserWarning):
    """A mesh file was read and repaired (duplicate vertices merged, degenerate faces
    dropped, ...): the message names the file and the repair. Emitted by
    :func:`nrp_core.mesh.io.load_shape`; the CLI prints each as one ``warning:`` line.
    Ignored by default elsewhere (library callers read ``Shape.warnings``); catch it with
    ``warnings.catch_warnings(record=True)`` and ``simplefilter("always", MeshRepairWarning)``."""


# library use stays as quiet as before; the CLI and the batch workers record them explicitly
warnings.filterwarnings("ignore", category=MeshRepairWarning)
