"""Issue #23 item 6: the mesh kinds of the fuzz corpus (:mod:`fuzz_corpus`) as Blender
objects, through the add-on's operators (the task layer behind them, run synchronously as
headless Blender runs them), plus wrong selections (a camera, a curve, an empty, nothing,
one object).

For each run: either the operator finishes, or it is refused with ONE error report that is
not an internal failure, no traceback is printed, and the scene is exactly as before
(objects, mesh data and attributes, custom properties, materials, images).
"""

from __future__ import annotations

import collections

import fuzz_corpus as fc
import numpy as np
import pytest

pytestmark = pytest.mark.blender

bpy = pytest.importorskip("bpy")

from blender_helpers import add_mesh, scene_fingerprint, select  # noqa: E402


def blender_meshes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """name -> ``(V (n, 3), F (m, 3))`` for the Blender corpus: the corpus geometry cases
    (as Blender keeps them: float32, faces validated) that a Blender mesh can hold."""
    out = {
        k: (v, f)
        for k, (v, f, _) in fc.geometry_cases().items()
        if k not in ("two_vertices", "flipped_duplicate_faces", "inverted_faces", "zero_area_face")
    }
    # a 2-corner face cannot be built (below as vertices only); the other three are the same
    # objects as duplicate_faces / a sphere / degenerate_faces once Blender has validated them
    V, F = fc.sphere()
    out["two_vertices"] = (V[:2], np.zeros((0, 3), np.int64))
    out["one_vertex"] = (V[:1], np.zeros((0, 3), np.int64))
    return out


MESHES = blender_meshes()
#: operator label -> how to run it on the scene prepared by :func:`_prepare`
OPERATORS = (
    "match_full",
    "match_partial",
    "find_parts",
    "solve_puzzle",
    "transfer_attribute",
    "transfer_colors",
    "deform",
)


def snapshot() -> tuple:
    """Everything a failed operator must leave alone."""
    objs = tuple(sorted((o.name, o.type, o.data.name if o.data else "") for o in bpy.data.objects))
    return (
        objs,
        tuple(sorted(scene_fingerprint().items())),
        tuple(sorted(m.name for m in bpy.data.materials)),
        tuple(sorted(i.name for i in bpy.data.images)),
        tuple(sorted(m.name for m in bpy.data.meshes)),
    )


def _good(name: str, scale: float = 1.0, half: bool = False):
    V, F = fc.half_sphere() if half else fc.sphere()
    return add_mesh(name, np.asarray(V) * scale, F, select=False)


def _matched_to(ob, partner) -> bool:
    """Write nrp_* results on ``ob`` pointing every vertex at ``partner``'s vertex 0 (False when
    the mesh cannot hold them, e.g. no vertices)."""
    from nrp_addon import mesh_io

    n = len(ob.data.vertices)
    if n == 0:
        return False
    mesh_io.write_results(
        ob,
        color=np.ones((n, 4)),
        match=np.zeros(n, np.int64),
        confidence=np.ones(n),
        part=np.zeros(n, np.int64),
        partner=partner.name,
        method="test",
    )
    return True


def _prepare(op: str, bad):
    """Build the rest of the scene for ``op`` around the object ``bad``; returns the call (or None when
    the role cannot be set up for this object)."""
    if op == "match_full":
        good = _good("Good")
        select([bad, good], good)
        return lambda: bpy.ops.nrp.match(mode="full")
    if op == "match_partial":  # the bad mesh as the whole, a good piece as the part
        piece = _good("Piece", half=True)
        select([piece, bad], bad)
        return lambda: bpy.ops.nrp.match(mode="partial")
    if op == "find_parts":
        piece = _good("Piece", half=True)
        select([piece, bad], bad)
        return lambda: bpy.ops.nrp.find_parts(k=1)
    if op == "solve_puzzle":
        piece = _good("Piece", half=True)
        select([piece, bad], piece)
        return lambda: bpy.ops.nrp.solve_puzzle()
    good = _good("Good")
    if bad.type != "MESH" or not _matched_to(bad, good):
        return None
    if op == "transfer_attribute":
        w = good.data.attributes.new("weight", "FLOAT", "POINT")
        w.data.foreach_set("value", np.linspace(0, 1, len(good.data.vertices), dtype=np.float32))
        select([good, bad], good)
        return lambda: bpy.ops.nrp.transfer(attribute="weight", precision="vertex")
    if op == "transfer_colors":
        c = good.data.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
        c.data.foreach_set("color", np.tile([1.0, 0.5, 0.2, 1.0], len(good.data.vertices)).astype(np.float32))
        select([good, bad], good)
        return lambda: bpy.ops.nrp.transfer_colors()
    if op == "deform":
        select([bad], bad)
        return lambda: bpy.ops.nrp.deform()
    raise KeyError(op)


def _run(call, capsys) -> tuple[str, str]:
    """``(class, message)``: ``finished`` | ``refused`` (one error report) | ``crashed``."""
    capsys.readouterr()
    try:
        result = call()
        message = ""
    except RuntimeError as exc:
        result, message = None, str(exc)
    _, err = capsys.readouterr()
    if "Traceback" in err or "report the traceback" in message or "failed:" in message:
        return "crashed", message + err[-1500:]
    if result is None:
        errors = [ln for ln in message.splitlines() if ln.strip().lower().startswith("error")]
        return ("refused" if len(errors) <= 1 else "crashed"), message
    return ("finished" if "FINISHED" in result else "cancelled"), message


@pytest.fixture(scope="module")
def tally() -> collections.Counter:
    return collections.Counter()


@pytest.mark.parametrize("op", OPERATORS)
@pytest.mark.parametrize("name", sorted(MESHES))
@pytest.mark.slow
def test_corpus_mesh_through_operator(scene, name, op, capsys, tally):
    V, F = MESHES[name]
    bad = add_mesh("Bad", V, F, select=False)
    call = _prepare(op, bad)
    if call is None:
        tally["skipped"] += 1
        pytest.skip("this object cannot hold the results the operator starts from")
    before = snapshot()
    kind, message = _run(call, capsys)
    tally[kind] += 1
    print(f"{name} via {op}: {kind} {message[:200]}")
    assert kind in ("finished", "refused"), f"{name} via {op}: {kind}: {message}"
    if kind == "refused":
        assert snapshot() == before, f"{name} via {op}: refused ({message}) but the scene changed"


def _wrong_object(kind: str):
    if kind == "camera":
        return bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    if kind == "curve":
        cu = bpy.data.curves.new("Curve", "CURVE")
        cu.splines.new("POLY").points.add(3)
        return bpy.data.objects.new("Curve", cu)
    if kind == "empty":
        return bpy.data.objects.new("Empty", None)
    if kind == "light":
        return bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    raise KeyError(kind)


SELECTIONS = ("camera", "curve", "empty", "light", "nothing", "one_mesh", "wrong_active_only")
SELECTION_OPS = {
    "match": lambda: bpy.ops.nrp.match(mode="full"),
    "find_parts": lambda: bpy.ops.nrp.find_parts(k=1),
    "solve_puzzle": lambda: bpy.ops.nrp.solve_puzzle(),
    "transfer": lambda: bpy.ops.nrp.transfer(attribute="x"),
    "transfer_colors": lambda: bpy.ops.nrp.transfer_colors(),
    "deform": lambda: bpy.ops.nrp.deform(),
}


@pytest.mark.parametrize("op", sorted(SELECTION_OPS))
@pytest.mark.parametrize("selection", SELECTIONS)
def test_wrong_selection(scene, selection, op, capsys, tally):
    good = _good("Good")
    other = _good("Other", scale=1.3)
    if selection == "nothing":
        select([], None)
    elif selection == "one_mesh":
        select([good], good)
    elif selection == "wrong_active_only":
        wrong = _wrong_object("empty")
        scene.collection.objects.link(wrong)
        select([wrong], wrong)
    else:
        wrong = _wrong_object(selection)
        scene.collection.objects.link(wrong)
        select([good, other, wrong], good)
    before = snapshot()
    kind, message = _run(SELECTION_OPS[op], capsys)
    tally[kind] += 1
    assert kind == "refused", f"{selection} via {op}: {kind}: {message}"
    assert snapshot() == before, f"{selection} via {op}: the scene changed"
    assert "Fix:" in message or "select" in message.lower(), message


def test_blender_corpus_summary(tally, capsys):
    """Counts per class, written to the test log; nothing crashed."""
    line = "blender fuzz corpus: " + ", ".join(f"{k} {v}" for k, v in sorted(tally.items()))
    with capsys.disabled():  # into the test log, whatever the capture mode
        print("\n" + line)
    assert tally["crashed"] == 0 and tally["cancelled"] == 0
