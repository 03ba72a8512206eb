"""Peak resident memory of a child process, measured in the child itself.

``os.wait4`` and ``getrusage(RUSAGE_CHILDREN)`` are not a child's own peak on Linux: a child
started by ``vfork``/``posix_spawn`` and ``exec`` (what :mod:`subprocess` does) starts its
``ru_maxrss`` from the parent's high-water mark, so a large parent makes every child look as
large. ``VmHWM`` in ``/proc/PID/status`` is the high-water mark of the process's own address
space since its ``exec``.
"""

from __future__ import annotations

#: ``python -c`` code that takes a path as its first argument, runs ``nrp_core.cli.main`` on
#: the rest and, at exit, writes its own ``VmHWM`` (kB) to the path.
NRP_WITH_PEAK = (
    "import atexit, sys\n"
    "out = sys.argv.pop(1)\n"
    "def _peak():\n"
    "    with open('/proc/self/status') as f:\n"
    "        kb = next(l for l in f if l.startswith('VmHWM')).split()[1]\n"
    "    with open(out, 'w') as f:\n"
    "        f.write(kb)\n"
    "atexit.register(_peak)\n"
    "from nrp_core.cli import main\n"
    "raise SystemExit(main())\n"
)


def high_water_gb(pid: int) -> float | None:
    """``VmHWM`` of a running process in GB (1e9 bytes), or None once it has gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM"):
                    return int(line.split()[1]) * 1e3 / 1e9
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    return None
