"""The protocol every add-on task follows, and the two ways its computation is started.

A task object holds only its settings (plain values given by the operator: a mode, a
precision, the :class:`~.core_call.CacheChoice`). One run is three steps:

1. ``data = task.read(context)`` (main thread): check the selection and turn the Blender
   objects into plain data (numpy arrays, names, settings); no bpy object is kept in it.
   Bad input raises :class:`nrp_core.errors.NRPInputError` with the text the user sees.
2. ``result = task.compute(data, progress)`` (worker thread, or a child process through
   :meth:`Task.core_call`): nrp_core calls on ``data`` only, never bpy; returns plain data.
   ``progress(fraction, message)`` may raise :class:`nrp_core.errors.NRPCancelled`.
3. ``summary = task.apply(context, data, result)`` (main thread): write the attributes,
   colours, vertex groups or shape keys and return a :class:`Summary`. A failure raises
   after every object touched has been put back, so the scene is as it was.

Nothing is written before step 3, so a cancelled or failed run leaves the scene exactly as
it was; a successful one is the operator's single undo step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

from .core_call import CoreCall

ProgressFn = Callable[[float, str], None]
#: a function that puts back exactly what one write changed
UndoFn = Callable[[], None]


@dataclass
class Summary:
    """What :meth:`Task.apply` reports: the panel's status line and the operator's INFO line.

    ``seconds``: the computation's wall time; ``matched_fraction`` / ``mean_confidence`` in
    [0, 1]; ``objects``: how many objects were written; ``quality``: the match quality in
    [0, 1], -1 when none; ``notes``: warnings for the user; ``written``: names of the objects
    that got ``nrp_color`` (the viewport shows it at once).
    """

    seconds: float
    matched_fraction: float
    mean_confidence: float
    objects: int
    message: str
    quality: float = -1.0
    notes: list[str] = field(default_factory=list)
    written: list[str] = field(default_factory=list)


class Task:
    """One operator's work, in the three steps of this module's docstring.

    Subclasses set ``label`` (the operator's name in reports), ``method`` (the name of the
    estimate model and of the ``nrp_method`` property) and ``HINT`` (how to select), and
    define :meth:`poll_problem`, :meth:`read`, :meth:`apply` and either :meth:`core_call`
    (one nrp_core function: it can then run in a child process) or :meth:`compute`.
    """

    label = "NRP"
    method = "nrp"
    HINT = ""

    @classmethod
    def poll_problem(cls, context) -> str | None:
        """Why this task cannot run in ``context`` (the greyed button's message), or None (main thread)."""
        return None

    def read(self, context) -> Any:
        """Main thread: the plain data :meth:`compute` and :meth:`apply` need; raises ``NRPInputError``."""
        raise NotImplementedError

    def core_call(self, data: Any) -> CoreCall | None:
        """The one nrp_core call that computes the result from ``data``, or None when :meth:`compute`
        does more than one call (it then runs in a worker thread only)."""
        return None

    def compute(self, data: Any, progress: ProgressFn) -> Any:
        """Any thread, no bpy: the result of the computation on ``data``; may raise ``NRPCancelled``."""
        call = self.core_call(data)
        if call is None:
            raise NotImplementedError(f"{type(self).__name__} defines neither core_call nor compute")
        return call.run(progress=progress)

    def apply(self, context, data: Any, result: Any) -> Summary:
        """Main thread: write ``result`` onto the objects ``data`` was read from; all or nothing."""
        raise NotImplementedError

    def vertex_counts(self, data: Any) -> list[int] | None:
        """Vertex count of every mesh the computation reads, for the time estimate (None: not estimated)."""
        return None


def start_job(task: Task, data: Any, use_process: bool = True):
    """Start ``task.compute`` on ``data`` for the interactive path (main thread).

    In a child process when the task has a :meth:`Task.core_call` and ``use_process`` (Blender's
    interface then never waits on it), else, or when no process can be started, in a worker
    thread. Returns a job with the interface of :class:`nrp_addon.jobs.Job`.
    """
    from .. import jobs

    call = task.core_call(data) if use_process else None
    if call is not None:
        try:
            return call.start_process()
        except (OSError, RuntimeError, ValueError) as exc:
            print(f"NRP {task.label}: no worker process ({exc}); computing in a thread instead")
    return jobs.Job(lambda progress: task.compute(data, progress)).start()


def write_all(writes: Iterable[Callable[[], UndoFn]]) -> None:
    """Run each write in turn (main thread); each returns the function that undoes it.

    When one raises, the writes done so far are undone, last first, and the exception is
    raised again: the objects are as they were before.
    """
    undo: list[UndoFn] = []
    try:
        for write in writes:
            undo.append(write())
    except BaseException:
        for u in reversed(undo):
            u()
        raise
