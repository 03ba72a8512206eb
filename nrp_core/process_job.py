"""Run one computation in a child process, with progress, cancel and errors (no bpy).

The Blender add-on's interactive path polls a job from the main thread. In a worker
*thread*, native calls that hold Python's GIL (CHOLMOD's factorisation, robust_laplacian's
tufted Laplacian, libigl) freeze Blender's interface for as long as they run, and a cancel
waits for the next progress call. In a child process neither happens: the interface thread
shares no GIL with it, and a cancel ends the process at once.

:class:`ProcessJob` has the interface of ``nrp_addon.jobs.Job`` (``start``, ``cancel``,
``cancelled``, ``done``, ``wait``, ``status``, ``result``, ``error``, ``elapsed``). The
function must be importable by name in a fresh interpreter (a module-level function of
``nrp_core``, e.g. :mod:`nrp_core.scene_calls`); it is called as ``fn(**kwargs,
progress=report)``.

The child is ``sys.executable -I -c ...`` (inside Blender, Blender's own Python), started
with :mod:`subprocess`, not :mod:`multiprocessing`, so it never re-imports the host's
``__main__`` (Blender's, or a script that imports bpy). It gets the parent's ``sys.path``
first, then the call; it answers with length-prefixed messages on its standard output:
progress, then the result or the exception. Arguments and answers are pickled, only on
these pipes between this process and its own child, never through files.
"""

from __future__ import annotations

import pickle
import struct
import subprocess
import sys
import threading
import time
from typing import Any, BinaryIO, Callable

from nrp_core.cache import cache_settings
from nrp_core.errors import NRPCancelled
from nrp_core.job_state import JobState

_HEADER = struct.Struct("<Q")  # byte length of the pickled message that follows

#: the child's program: read the path and the call from stdin, answer on the saved stdout
_CHILD = """
import os, sys
out = os.fdopen(os.dup(1), "wb")
os.dup2(2, 1)  # anything the computation prints goes to stderr, not into the answers
import pickle, struct
header = struct.Struct("<Q")
def read():
    n, = header.unpack(sys.stdin.buffer.read(header.size))
    return sys.stdin.buffer.read(n)
sys.path[:] = pickle.loads(read())
note = pickle.dumps(("progress", 0.0, "worker process: loading nrp_core"))
out.write(header.pack(len(note)) + note)
out.flush()
from nrp_core.process_job import child_main
child_main(read(), out)
"""


def write_frame(stream: BinaryIO, data: bytes) -> None:
    """Write ``data`` with its length in front and flush."""
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def send(stream: BinaryIO, message: Any) -> None:
    """Write one length-prefixed pickled message and flush."""
    write_frame(stream, pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))


def receive(stream: BinaryIO) -> Any:
    """Read one message written by :func:`send`; ``EOFError`` when the stream ends first."""
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        raise EOFError("the stream ended")
    (n,) = _HEADER.unpack(head)
    data = stream.read(n)
    if len(data) < n:
        raise EOFError("the stream ended inside a message")
    return pickle.loads(data)


def child_main(call: bytes, out: BinaryIO) -> None:
    """In the child: run the pickled ``(fn, kwargs, cache)``; send progress, then the result or the error."""

    def report(fraction: float, message: str) -> None:
        send(out, ("progress", float(fraction), str(message)))

    try:
        report(0.0, "worker process: reading the meshes")
        fn, kwargs, cache = pickle.loads(call)
        directory, max_bytes = cache if cache is not None else (None, None)
        with cache_settings(directory, max_bytes):
            answer = ("result", fn(**kwargs, progress=report))
    except BaseException as exc:  # handed to the parent, never lost
        answer = ("error", exc)
    try:
        send(out, answer)
    except OSError:  # the parent has gone (cancelled, or Blender closed): nobody to answer
        return
    except Exception:  # an answer that does not pickle: the exception's type and text
        exc = answer[1] if answer[0] == "error" else None
        send(out, ("error", RuntimeError(f"{type(exc).__name__}: {exc}" if exc else "the result could not be sent")))


class ProcessJob(JobState):
    """``fn(**kwargs, progress=...)`` in a child process; see the module docstring.

    ``cache``: ``(directory or None, max_bytes or None)`` for :func:`nrp_core.cache.cache_settings`
    in the child. After :attr:`done` exactly one of ``result`` / ``error`` is meaningful;
    ``error`` is :class:`NRPCancelled` after a cancel, and a ``RuntimeError`` naming the exit
    code when the child died without an answer (killed, out of memory).
    """

    def __init__(self, fn: Callable, kwargs: dict[str, Any], cache: tuple | None = None) -> None:
        super().__init__("starting a worker process")
        self._fn, self._kwargs, self._cache = fn, dict(kwargs), cache
        self._process = None

    def start(self) -> "ProcessJob":
        """Start the child (raises ``OSError`` when no process can be started)."""
        call = pickle.dumps((self._fn, self._kwargs, self._cache), protocol=pickle.HIGHEST_PROTOCOL)
        self.started = time.perf_counter()
        flags = getattr(subprocess, "CREATE_NO_WINDOW", 0)  # Windows: no console window pops up
        self._process = subprocess.Popen(
            [sys.executable, "-I", "-c", _CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE, creationflags=flags
        )
        threading.Thread(target=self._listen, args=(call,), name="nrp-job-listener", daemon=True).start()
        return self

    def _listen(self, call: bytes) -> None:
        """Send the call, then read the child's messages until it answers or ends (blocking
        reads release the GIL)."""
        proc = self._process
        try:
            send(proc.stdin, list(sys.path))
            write_frame(proc.stdin, call)  # already pickled: a failure to pickle is raised by start()
            proc.stdin.close()
            while True:
                kind, *payload = receive(proc.stdout)
                if kind == "progress":
                    self._set_status(payload[0], payload[1])
                elif kind == "result":
                    self.result = payload[0]
                    break
                else:
                    self.error = payload[0]
                    break
        except (EOFError, OSError):  # the child ended without an answer
            code = proc.wait()
            if not self._cancel.is_set():
                self.error = RuntimeError(
                    f"the worker process ended without a result (exit code {code}); "
                    "it may have run out of memory. Fix: see the system console for its "
                    "messages, or switch 'Compute in a separate process' off in the preferences"
                )
        except Exception as exc:  # an answer that could not be unpickled
            self.error = exc
        finally:
            if self._cancel.is_set():
                self.result, self.error = None, NRPCancelled("cancelled by the user")
            if proc.poll() is None:
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            proc.stdout.close()
            self.elapsed = time.perf_counter() - self.started
            self._done.set()

    def cancel(self) -> None:
        """Stop the child at once; the job is done as soon as the process has ended."""
        super().cancel()
        if self._process is not None and self._process.poll() is None:
            self._process.kill()
