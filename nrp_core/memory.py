"""Large temporary arrays without transparent-huge-page stalls.

numpy asks the Linux kernel for transparent huge pages (``madvise(MADV_HUGEPAGE)``) on
every array of 4 MiB or more. Where the kernel's THP ``defrag`` setting is ``madvise``,
``defer+madvise`` or ``always`` (``madvise`` is the common distribution default), a page
fault in such an array may compact memory before it returns, so the first write to a
fresh array of tens of megabytes can stall many times longer than without the advice
(``NUMPY_MADVISE_HUGEPAGE=0``); the full matcher allocates arrays of that size by the dozen.

:func:`without_hugepage_advice` turns numpy's advice off for the duration of a call and
restores the previous setting when the last call running in the process is done
(:class:`~nrp_core.process_setting.ProcessSetting`), so the host application (Blender, a
pipeline) is left as it was. It changes no result, only where the pages come from. It does
nothing where the kernel cannot stall (other systems, ``defrag`` ``defer`` or ``never``) or
where the user chose explicitly through ``NUMPY_MADVISE_HUGEPAGE``. The setting is
process-wide: another thread running numpy meanwhile also goes without the advice (a speed
hint, never a result).
"""

from __future__ import annotations

import contextlib
import functools
import os
from pathlib import Path
from typing import Callable, Iterator, TypeVar

from nrp_core.process_setting import ProcessSetting

try:  # numpy >= 2
    from numpy._core.multiarray import _set_madvise_hugepage
except ImportError:  # numpy 1.x
    from numpy.core.multiarray import _set_madvise_hugepage

THP_DEFRAG = Path("/sys/kernel/mm/transparent_hugepage/defrag")
STALLING_DEFRAG = ("always", "madvise", "defer+madvise")  # modes that compact on a fault in advised memory

F = TypeVar("F", bound=Callable)

#: the advice is off while any thread is inside a guarded call (the setting is process-wide)
_NO_ADVICE = ProcessSetting(lambda: _set_madvise_hugepage(False), _set_madvise_hugepage)


def thp_defrag_mode(path: Path = THP_DEFRAG) -> str | None:
    """The kernel's selected THP defrag mode (the bracketed word of ``path``), ``None`` if unreadable."""
    try:
        text = path.read_text()
    except OSError:
        return None
    start, end = text.find("["), text.find("]")
    return text[start + 1 : end] if 0 <= start < end else None


def advice_may_stall(path: Path = THP_DEFRAG) -> bool:
    """True when numpy's huge-page advice can make page faults wait for memory compaction."""
    return thp_defrag_mode(path) in STALLING_DEFRAG


@contextlib.contextmanager
def no_hugepage_advice() -> Iterator[None]:
    """Within the block numpy gives no huge-page advice (where it may stall; see the module docstring)."""
    if "NUMPY_MADVISE_HUGEPAGE" in os.environ or not advice_may_stall():
        yield
        return
    with _NO_ADVICE.held():
        yield


def without_hugepage_advice(func: F) -> F:
    """Decorator: run ``func`` inside :func:`no_hugepage_advice`."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with no_hugepage_advice():
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
