"""Build the installable Blender extension zips (``nrp extension build``); never imports bpy.

Steps:

1. stage ``nrp_addon/*`` into a temporary source folder;
2. bundle the wheels the add-on needs into ``wheels/``: ``nrp_core`` itself (a
   ``py3-none-any`` wheel written here), and, downloaded with ``pip download
   --only-binary=:all: --no-deps --python-version 3.11 --platform ...``, one wheel
   per core dependency of ``pyproject.toml`` (``[project].dependencies``, the one
   source of truth, see :func:`wheel_specs`) except what Blender ships (``numpy``):
   one ``cp311`` wheel per platform for the compiled ones (``scipy``, ``libigl``,
   ``robust_laplacian``), one ``py3-none-any`` wheel for the pure ones
   (``trimesh``, ``threadpoolctl``), plus the optional ``cholespy`` where a
   ``cp311`` wheel exists for the platform. Versions are pinned in
   :data:`WHEEL_PINS` (scipy 1.15.3 is the newest that imports on Blender 4.2's
   numpy 1.24, blender-notes §1.4);
3. write the manifest (the template ``nrp_addon/blender_manifest.toml`` plus the
   ``platforms`` and ``wheels`` lists) and run Blender's own standalone extension
   tool (``blender_ext.py build --split-platforms``, shipped in the bpy wheel);
4. validate every zip with the same tool (``blender_ext.py validate``, with tag checks).

The tool is found in the installed ``bpy`` package (located with
``importlib.util.find_spec``, which does not import it), in ``$NRP_BLENDER_EXT``,
or passed explicitly; without it the build stops with a clear error.
"""

from __future__ import annotations

import base64
import glob
import hashlib
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from nrp_core import __version__
from nrp_core.cache import default_cache_dir
from nrp_core.errors import NRPInputError

REPO_ROOT = Path(__file__).resolve().parents[1]
ADDON_DIR = REPO_ROOT / "nrp_addon"
EXTENSION_ID = "nrp"

#: Blender platform -> pip ``--platform`` tags to accept (several: wheels are tagged
#: with different manylinux / macOS floors, blender-notes §1.4).
PLATFORM_TAGS: dict[str, list[str]] = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_13_0_arm64", "macosx_14_0_arm64"],
    "macos-x64": [
        "macosx_10_9_x86_64",
        "macosx_10_13_x86_64",
        "macosx_10_14_x86_64",
        "macosx_10_15_x86_64",
        "macosx_11_0_x86_64",
    ],
}
PLATFORMS = tuple(PLATFORM_TAGS)

PYPROJECT = REPO_ROOT / "pyproject.toml"
#: ``[project].dependencies`` of pyproject.toml, used when that file is absent (nrp_core
#: installed from a wheel, e.g. inside Blender); ``tests/test_addon_extension.py`` keeps
#: it equal to pyproject.toml.
CORE_DEPENDENCIES = (
    "numpy>=1.24",
    "scipy>=1.12",
    "trimesh>=4.0",
    "libigl>=2.5",
    "robust_laplacian>=1.0",
    "threadpoolctl>=3.1",
)
#: Distributions Blender itself ships: never bundled (blender-notes §0.2).
BLENDER_SHIPS = frozenset({"numpy"})
#: The exact version bundled for each distribution, chosen for Blender 4.2-5.0 (CPython
#: 3.11, numpy 1.24-1.26): scipy 1.15.3 is the newest that imports on Blender 4.2's
#: numpy 1.24 (1.16 needs numpy >= 1.25, blender-notes §1.4). A core dependency without
#: a pin is still bundled (its pyproject requirement, newest match), and a test fails.
WHEEL_PINS = {
    "scipy": "1.15.3",
    "libigl": "2.6.3",
    "trimesh": "5.2.4",
    "robust_laplacian": "1.1.0",
    "threadpoolctl": "3.8.0",
    "cholespy": "2.2.0",
}
#: Pure-Python distributions: one ``py3-none-any`` wheel for every platform. Every
#: other bundled distribution is compiled: one ``cp311`` wheel per platform.
PURE = frozenset({"trimesh", "threadpoolctl"})
#: Optional extras bundled where their ``cp311`` wheel exists for a platform and left
#: out cleanly where it does not (the core falls back: SuperLU instead of CHOLMOD).
#: cholespy 2.2.0 has wheels for all four platforms (checked with ``pip download``).
OPTIONAL_BUNDLED = ("cholespy",)
#: Distribution -> import name, where they differ.
IMPORT_NAMES = {"libigl": "igl"}


def normalize_name(requirement: str) -> str:
    """The distribution name of a requirement (``"robust-laplacian>=1.0"`` -> ``"robust_laplacian"``),
    spelled as in wheel file names."""
    m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement)
    if not m:
        raise NRPInputError(f"cannot read the requirement {requirement!r}. Fix: correct pyproject.toml.")
    return re.sub(r"[-_.]+", "_", m.group(1)).lower()


def core_dependencies(pyproject: str | os.PathLike | None = None) -> list[str]:
    """``[project].dependencies`` of nrp's pyproject.toml, or :data:`CORE_DEPENDENCIES`
    when that file is absent (or belongs to another project)."""
    path = Path(pyproject) if pyproject is not None else PYPROJECT
    if not path.is_file():
        return list(CORE_DEPENDENCIES)
    with open(path, "rb") as fh:
        project = tomllib.load(fh).get("project", {})
    if project.get("name") != "nrp":
        return list(CORE_DEPENDENCIES)
    return [str(r) for r in project.get("dependencies", [])]


@dataclass(frozen=True)
class WheelSpec:
    """One bundled distribution: ``dist`` (wheel-file spelling), ``requirement`` (for pip),
    ``pure`` (one wheel for all platforms), ``optional`` (skipped where no wheel exists),
    ``pinned`` (an exact version from :data:`WHEEL_PINS`)."""

    dist: str
    requirement: str
    pure: bool
    optional: bool = False
    pinned: bool = True

    @property
    def import_name(self) -> str:
        return IMPORT_NAMES.get(self.dist, self.dist)


def wheel_specs(dependencies: Sequence[str] | None = None) -> list[WheelSpec]:
    """The wheels every zip bundles (besides ``nrp_core``): each core dependency (default:
    :func:`core_dependencies`) minus :data:`BLENDER_SHIPS`, then :data:`OPTIONAL_BUNDLED`."""
    deps = core_dependencies() if dependencies is None else list(dependencies)
    specs: list[WheelSpec] = []
    seen: set[str] = set()
    for req, optional in [(r, False) for r in deps] + [(o, True) for o in OPTIONAL_BUNDLED]:
        name = normalize_name(req)
        if name in BLENDER_SHIPS or name in seen:
            continue
        seen.add(name)
        if name in WHEEL_PINS:
            specs.append(WheelSpec(name, f"{name}=={WHEEL_PINS[name]}", name in PURE, optional))
        else:
            specs.append(WheelSpec(name, req.strip(), name in PURE, optional, pinned=False))
    return specs


def wheel_plan(
    platforms: Sequence[str] | None = None, dependencies: Sequence[str] | None = None
) -> dict[str, list[WheelSpec]]:
    """{platform: the wheels its zip bundles (before optional ones are found missing)}."""
    specs = wheel_specs(dependencies)
    return {p: list(specs) for p in (platforms or PLATFORMS)}


_SPECS = wheel_specs()  # pyproject.toml read once, at import
#: Compiled wheels, one per platform: (distribution, pip requirement); optional ones included.
PLATFORM_WHEELS = [(s.dist, s.requirement) for s in _SPECS if not s.pure]
#: Pure-Python wheels, one for all platforms.
PURE_WHEELS = [(s.dist, s.requirement) for s in _SPECS if s.pure]
#: Import names the add-on may use at run time -> where they come from inside Blender.
RUNTIME_MODULES = {"numpy": "Blender", **{s.import_name: s.dist for s in _SPECS}, "nrp_core": "nrp_core"}

PYTHON_VERSION = "3.11"  # Blender 4.2 - 5.0

Log = Callable[[str], None]


@dataclass
class BuildResult:
    """``zips``: {platform: path}; ``sizes``: {platform: bytes}; ``wheels``: {platform: [file names]};
    ``skipped``: {platform: [optional distributions with no wheel for it]}."""

    zips: dict[str, Path] = field(default_factory=dict)
    sizes: dict[str, int] = field(default_factory=dict)
    wheels: dict[str, list[str]] = field(default_factory=dict)
    skipped: dict[str, list[str]] = field(default_factory=dict)  # optional dists with no wheel there
    validated: dict[str, str] = field(default_factory=dict)
    seconds: float = 0.0


# ------------------------------------------------------------- Blender's tool
def find_blender_ext(explicit: str | os.PathLike | None = None) -> Path:
    """Path of Blender's standalone ``blender_ext.py`` (in the bpy wheel); clear error if absent."""
    if explicit:
        if Path(explicit).is_file():
            return Path(explicit)
        raise NRPInputError(
            f"'{explicit}' is not a file. Fix: pass the path of Blender's "
            "<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py, or leave --blender-ext out "
            "to use the one in the installed bpy module."
        )
    candidates: list[Path] = []
    if os.environ.get("NRP_BLENDER_EXT"):
        candidates.append(Path(os.environ["NRP_BLENDER_EXT"]))
    try:
        spec = importlib.util.find_spec("bpy")  # locates, does not import
    except (ImportError, ValueError):
        spec = None
    if spec is not None:
        roots = list(spec.submodule_search_locations or []) or ([str(Path(spec.origin).parent)] if spec.origin else [])
        for root in roots:
            candidates += [
                Path(p)
                for p in sorted(
                    glob.glob(os.path.join(root, "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py"))
                )
            ]
    for c in candidates:
        if c.is_file():
            return c
    raise NRPInputError(
        "Blender's extension tool (blender_ext.py) was not found, so the zips cannot be built or validated. "
        "Fix: install the bpy module into this Python (pip install bpy==5.0.1 'numpy<2'), or pass "
        "--blender-ext PATH (or set $NRP_BLENDER_EXT) to <Blender>/<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py."
    )


def valid_tags_file(blender_ext: Path) -> Path | None:
    """Blender's list of valid tags next to the tool, when present."""
    ver_dir = blender_ext.parents[4]  # .../<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py
    p = ver_dir / "scripts" / "modules" / "_bpy_internal" / "extensions" / "tags.py"
    return p if p.is_file() else None


def _run_tool(blender_ext: Path, args: Sequence[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(blender_ext), *args], capture_output=True, text=True)


def validate(path: str | os.PathLike, blender_ext: Path | None = None) -> str:
    """Validate an extension folder or zip with Blender's tool (tags checked); returns its output."""
    tool = blender_ext or find_blender_ext()
    args = ["validate", str(path)]
    tags = valid_tags_file(tool)
    if tags is not None:
        args.append(f"--valid-tags={tags}")
    proc = _run_tool(tool, args)
    out = (proc.stdout + proc.stderr).strip()
    if proc.returncode != 0:
        raise NRPInputError(
            f"Blender's validator rejected '{path}': {out}. Fix: correct nrp_addon/blender_manifest.toml."
        )
    return out


# -------------------------------------------------------------------- wheels
def _record_line(arcname: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{arcname},sha256={digest},{len(data)}"


def build_core_wheel(out_dir: str | os.PathLike) -> Path:
    """Write ``nrp_core-<version>-py3-none-any.whl`` (the ``nrp_core`` package only) into ``out_dir``.

    Written directly (a wheel is a zip with a ``.dist-info``), so no build backend or
    network is needed. Files are added in sorted order with a fixed timestamp, so the
    same sources give the same bytes.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    src = REPO_ROOT / "nrp_core"
    files = sorted(
        p for p in src.rglob("*") if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".pyc", ".pyo")
    )
    dist = f"nrp_core-{__version__}.dist-info"
    meta = {
        f"{dist}/METADATA": (
            f"Metadata-Version: 2.1\nName: nrp_core\nVersion: {__version__}\n"
            "Summary: nrp core library (bundled in the nrp Blender extension)\n"
            "License: GPL-3.0-or-later\nRequires-Python: >=3.11\n"
            + "".join(f"Requires-Dist: {r}\n" for r in core_dependencies())
        ),
        f"{dist}/WHEEL": "Wheel-Version: 1.0\nGenerator: nrp_core.extension_build\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
        f"{dist}/top_level.txt": "nrp_core\n",
    }
    path = out_dir / f"nrp_core-{__version__}-py3-none-any.whl"
    record: list[str] = []
    tmp = path.with_suffix(".whl.part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:

        def add(arcname: str, data: bytes) -> None:
            info = zipfile.ZipInfo(arcname, date_time=(2020, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, data)
            record.append(_record_line(arcname, data))

        for f in files:
            add("nrp_core/" + f.relative_to(src).as_posix(), f.read_bytes())
        for name, text in meta.items():
            add(name, text.encode())
        record.append(f"{dist}/RECORD,,")
        info = zipfile.ZipInfo(f"{dist}/RECORD", date_time=(2020, 1, 1, 0, 0, 0))
        zf.writestr(info, ("\n".join(record) + "\n").encode())
    os.replace(tmp, path)
    return path


#: pip's words for "no wheel of that version for that platform" (as opposed to no network).
_NO_WHEEL = "No matching distribution found"
_NETWORK = (
    "NewConnectionError",
    "Max retries exceeded",
    "Network is unreachable",
    "Temporary failure in name resolution",
    "ConnectionError",
    "ReadTimeoutError",
)


def _pip_download(
    requirement: str, dest: Path, platform_tags: Sequence[str] | None, log: Log, optional: bool = False
) -> Path | None:
    """Download one wheel (no dependencies) into ``dest``; return its path.

    ``optional``: return ``None`` instead of raising when pip finds no wheel for the
    platform (a network failure still raises).
    """
    dest.mkdir(parents=True, exist_ok=True)
    dist = normalize_name(requirement)
    pattern = dist + "-*.whl"
    version = requirement.split("==", 1)[1] if "==" in requirement else None
    if version:
        have = sorted(dest.glob(f"{dist}-{version}-*.whl"))
        if have:
            return have[0]
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "download",
        "--only-binary=:all:",
        "--no-deps",
        "--disable-pip-version-check",
        "--python-version",
        PYTHON_VERSION,
        "-d",
        str(dest),
        requirement,
    ]
    if platform_tags:
        cmd += ["--implementation", "cp", "--abi", "cp311"]
        for t in platform_tags:
            cmd += ["--platform", t]
    log(f"downloading {requirement} ({platform_tags[0] if platform_tags else 'any platform'})")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        text = proc.stdout + proc.stderr
        if optional and _NO_WHEEL in text and not any(w in text for w in _NETWORK):
            log(
                f"no {requirement} wheel for {platform_tags[0] if platform_tags else 'any platform'}: left out (optional)"
            )
            return None
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise NRPInputError(
            f"could not download the wheel {requirement} for {platform_tags or 'all platforms'}: {' / '.join(tail)}. "
            "Fix: check the network connection (PyPI must be reachable), or put the wheel into the wheel cache "
            f"folder '{dest}' by hand and run the build again."
        )
    found = sorted(dest.glob(pattern), key=lambda p: p.stat().st_mtime)
    if version:
        found = [p for p in found if p.name.split("-")[1] == version] or found
    if not found:
        raise NRPInputError(f"pip reported success but no {pattern} is in '{dest}'. Fix: clear that folder and retry.")
    return found[-1]


def default_wheel_cache() -> Path:
    return default_cache_dir() / "extension-wheels"


# ------------------------------------------------------------------ manifest
def manifest_text(platforms: Sequence[str], wheels: Sequence[str], template: Path | None = None) -> str:
    """The template manifest with ``platforms`` and ``wheels`` (``./wheels/<file>``) filled in."""
    text = (template or ADDON_DIR / "blender_manifest.toml").read_text(encoding="utf-8")
    plat = "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]"
    wl = "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]"
    new, n = re.subn(r"^platforms\s*=\s*\[[^\]]*\]", plat + "\n" + wl, text, count=1, flags=re.M)
    if n != 1:
        raise NRPInputError("nrp_addon/blender_manifest.toml has no 'platforms = [...]' line. Fix: restore it.")
    return new


def stage_source(stage: Path) -> None:
    """Copy the add-on's files (not caches) into ``stage``."""
    for p in sorted(ADDON_DIR.rglob("*")):
        rel = p.relative_to(ADDON_DIR)
        if "__pycache__" in rel.parts or p.suffix in (".pyc", ".pyo") or rel.name.startswith("."):
            continue
        target = stage / rel
        if p.is_dir():
            target.mkdir(parents=True, exist_ok=True)
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, target)


def build(
    output_dir: str | os.PathLike,
    platforms: Sequence[str] | None = None,
    *,
    wheel_cache: str | os.PathLike | None = None,
    blender_ext: str | os.PathLike | None = None,
    log: Log | None = None,
) -> BuildResult:
    """Build and validate one extension zip per platform into ``output_dir``.

    ``platforms``: a subset of :data:`PLATFORMS` (default: all four). Downloads the
    wheels it lacks into ``wheel_cache`` (default: ``<nrp cache>/extension-wheels``).
    Returns the zip paths and sizes. Raises :class:`NRPInputError` with a fix for a
    missing tool, an unknown platform, or a failed download.
    """
    log = log or (lambda m: None)
    t0 = time.perf_counter()
    platforms = list(platforms or PLATFORMS)
    unknown = [p for p in platforms if p not in PLATFORM_TAGS]
    if unknown:
        raise NRPInputError(f"unknown platform(s) {unknown}. Fix: choose from {', '.join(PLATFORMS)}.")
    tool = find_blender_ext(blender_ext)
    cache = Path(wheel_cache) if wheel_cache else default_wheel_cache()
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = BuildResult()
    with tempfile.TemporaryDirectory(prefix="nrp-ext-") as tmp:
        stage = Path(tmp) / EXTENSION_ID
        stage.mkdir()
        stage_source(stage)
        wheels_dir = stage / "wheels"
        wheels_dir.mkdir(exist_ok=True)
        listed: list[str] = [build_core_wheel(wheels_dir).name]
        common = list(listed)
        specs = wheel_specs()
        for spec in [s for s in specs if not s.pinned]:
            log(f"warning: {spec.dist} has no pin in WHEEL_PINS; bundling the newest {spec.requirement}")
        for spec in [s for s in specs if s.pure]:
            w = _pip_download(spec.requirement, cache / "any", None, log, optional=spec.optional)
            if w is None:
                continue
            shutil.copy2(w, wheels_dir / w.name)
            listed.append(w.name)
            common.append(w.name)
        per_platform: dict[str, list[str]] = {}
        # required wheels first: an optional one missing right after them is missing, not offline
        for plat in platforms:
            per_platform[plat] = []
            result.skipped[plat] = []
            for spec in sorted((s for s in specs if not s.pure), key=lambda s: s.optional):
                w = _pip_download(spec.requirement, cache / plat, PLATFORM_TAGS[plat], log, optional=spec.optional)
                if w is None:
                    result.skipped[plat].append(spec.dist)
                    continue
                shutil.copy2(w, wheels_dir / w.name)
                if w.name not in listed:
                    listed.append(w.name)
                per_platform[plat].append(w.name)
        (stage / "blender_manifest.toml").write_text(manifest_text(platforms, listed), encoding="utf-8")
        validate(stage, tool)
        log(f"building {', '.join(platforms)} with Blender's extension tool")
        proc = _run_tool(tool, ["build", "--source-dir", str(stage), "--output-dir", str(out), "--split-platforms"])
        if proc.returncode != 0:
            raise NRPInputError(
                f"Blender's extension build failed: {(proc.stdout + proc.stderr).strip()}. "
                "Fix: run 'nrp extension build' again with a clean wheel cache; report it if it persists."
            )
        for plat in platforms:
            z = out / f"{EXTENSION_ID}-{_manifest_version()}-{plat.replace('-', '_')}.zip"
            if not z.is_file():
                raise NRPInputError(
                    f"Blender's tool did not write '{z.name}'. Output: {proc.stdout.strip()}. Fix: report this."
                )
            result.validated[plat] = validate(z, tool)
            result.zips[plat] = z
            result.sizes[plat] = z.stat().st_size
            result.wheels[plat] = common + per_platform[plat]
            log(f"{z.name}: {z.stat().st_size / 1e6:.1f} MB, validated")
    result.seconds = time.perf_counter() - t0
    return result


def _manifest_version() -> str:
    m = re.search(r'^version\s*=\s*"([^"]+)"', (ADDON_DIR / "blender_manifest.toml").read_text(encoding="utf-8"), re.M)
    return m.group(1) if m else __version__
