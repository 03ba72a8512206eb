"""The operators (``bpy.ops.nrp.*``).

Every operator does its full work in ``execute``, so scripts, ``blender --background``
and the bpy module get the same result as the UI. From the UI, ``invoke`` runs the
same task (:mod:`.tasks`) with its computation in a worker process or thread
(:func:`.tasks.base.start_job`) and a modal timer keeps the progress bar moving; Esc
cancels. Both paths run the task's three steps: ``read`` and ``apply`` on the main thread,
``compute`` off it. Nothing is written before the computation has finished, so a cancelled
or failed run leaves the scene as it was; a successful one is a single undo step
(``bl_options = {'REGISTER', 'UNDO'}``, with a redo panel).
"""

import traceback

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from nrp_core.errors import NRPCancelled, NRPInputError

from . import estimate, mesh_io, prefs, viewport
from .props import MODE_ITEMS
from .tasks import base
from .tasks.deform import DeformTask
from .tasks.fields import AttributeTask, ColorsTask
from .tasks.match import MatchTask
from .tasks.parts import FindPartsTask
from .tasks.puzzle import SolvePuzzleTask
from .tasks.shape_keys import EditTask
from .tasks.texture import TextureTask
from .tasks.transfer import PRECISION_ITEMS
from .tasks.uvs import UVsTask
from .tasks.vertex_groups import VertexGroupsTask, task_for_attribute

_PROGRESS_STEPS = 1000


def record_status(context, label: str, summary: base.Summary) -> None:
    """The panel's status line (``scene.nrp.last_*``) from a task's :class:`~.tasks.base.Summary`."""
    s = context.scene.nrp
    s.last_operator = label
    s.last_seconds = float(summary.seconds)
    s.last_matched_fraction = float(summary.matched_fraction)
    s.last_mean_confidence = float(summary.mean_confidence)
    s.last_quality = float(summary.quality)
    s.last_message = str(summary.message)
    s.last_notes = "\n".join(summary.notes)


class _JobOperator:
    """Mixin: poll with explanations, synchronous execute, threaded modal invoke."""

    bl_options = {"REGISTER", "UNDO"}
    task_class: type[base.Task] = MatchTask

    @classmethod
    def poll(cls, context):
        problem = cls.task_class.poll_problem(context)
        if problem:
            cls.poll_message_set(problem)
            return False
        return True

    # subclasses: build the task (its settings) from the operator's properties
    def make_task(self, context) -> base.Task:
        raise NotImplementedError

    def _read(self, context):
        """``(task, data)`` of this run (main thread); ``NRPInputError`` for bad input."""
        task = self.make_task(context)
        return task, task.read(context)

    def sync_from_scene(self, context) -> None:
        """Properties the caller did not set take the panel's scene settings (``scene.nrp``).

        Called from ``execute`` too: headless, ``'INVOKE_DEFAULT'`` goes straight there."""

    # -- reporting
    def _fail(self, context, message: str) -> set:
        self.report({"ERROR"}, message)
        return {"CANCELLED"}

    def _cancelled(self, context) -> set:
        self.report({"WARNING"}, f"NRP {self.task_class.label} cancelled; nothing was changed")
        return {"CANCELLED"}

    def _internal(self, exc: BaseException) -> set:
        traceback.print_exception(exc)
        self.report(
            {"ERROR"},
            f"NRP {self.task_class.label} failed: {type(exc).__name__}: {exc}. Nothing was changed. "
            "Fix: see the system console (Window > Toggle System Console) and report the traceback",
        )
        return {"CANCELLED"}

    def _finish(self, context, task, data, result) -> set:
        try:
            summary = task.apply(context, data, result)
        except NRPInputError as exc:
            return self._fail(context, str(exc))
        except Exception as exc:
            return self._internal(exc)
        record_status(context, task.label, summary)
        for note in summary.notes:
            self.report({"WARNING"}, note)
        viewport.show_result(context, summary.written)  # Match / Find Parts / Puzzle: nrp_color at once
        self.report(
            {"INFO"},
            f"NRP {task.label}: {summary.message} in {summary.seconds:.1f} s, "
            f"{100 * summary.matched_fraction:.0f}% matched, "
            f"mean confidence {summary.mean_confidence:.2f}"
            + (f", quality {summary.quality:.2f}" if summary.quality >= 0 else ""),
        )
        return {"FINISHED"}

    # -- synchronous path (scripts, headless); a redo from the panel is handed to invoke
    def execute(self, context):
        self.sync_from_scene(context)
        if self.options.is_repeat and not bpy.app.background and context.window is not None:
            return self._rerun_in_worker(context)
        try:
            task, data = self._read(context)
        except NRPInputError as exc:
            return self._fail(context, str(exc))
        wm = context.window_manager
        wm.progress_begin(0, _PROGRESS_STEPS)
        try:
            result = task.compute(data, lambda f, msg: wm.progress_update(int(f * _PROGRESS_STEPS)))
        except NRPCancelled:
            return self._cancelled(context)
        except NRPInputError as exc:
            return self._fail(context, str(exc))
        except Exception as exc:
            return self._internal(exc)
        finally:
            wm.progress_end()
        return self._finish(context, task, data, result)

    def _rerun_in_worker(self, context) -> set:
        """Redo (F9, Adjust Last Operation): Blender calls ``execute`` on the main thread, which
        would freeze the UI for the whole computation. Instead this run ends at once with the
        scene as the redo left it (the previous result undone), and a timer starts the same
        operator with the new settings through ``invoke``: worker process, progress bar, Esc."""
        values = {
            p.identifier: getattr(self, p.identifier)
            for p in self.bl_rna.properties
            if not p.is_readonly and p.identifier != "rna_type"
        }
        group, name = self.bl_idname.split(".")
        op = getattr(getattr(bpy.ops, group), name)
        window, area, region = context.window, context.area, context.region
        label = self.task_class.label

        def start():  # on the main thread, outside this operator (which Blender frees after execute)
            try:
                with bpy.context.temp_override(window=window, area=area, region=region):
                    op("INVOKE_DEFAULT", **values)
            except (RuntimeError, ReferenceError, TypeError) as exc:  # window closed, or the poll failed
                print(f"NRP {label}: the redo could not start: {exc}")
            return None  # run once

        bpy.app.timers.register(start, first_interval=0.0)
        self.report({"INFO"}, f"NRP {label}: running again with the new settings (Esc cancels)")
        return {"FINISHED"}

    # -- interactive path: worker thread + modal timer
    def invoke(self, context, event):
        self.sync_from_scene(context)
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            task, data = self._read(context)
        except NRPInputError as exc:
            return self._fail(context, str(exc))
        self._task, self._data = task, data
        self._job = base.start_job(task, data, prefs.use_process(context))  # a worker process where it can
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, _PROGRESS_STEPS)
        wm.modal_handler_add(self)
        phrase = estimate.status_phrase(task.method, task.vertex_counts(data))
        self._estimate = "" if phrase == "starting" else f", {phrase}"  # kept on the status line while it runs
        self._status(context, f"NRP {task.label}: {phrase} (Esc cancels)")
        return {"RUNNING_MODAL"}

    def _status(self, context, text: str | None) -> None:
        if context.workspace is not None:
            context.workspace.status_text_set(text)

    def _cleanup(self, context) -> None:
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        self._status(context, None)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS" and not job.cancelled:
            job.cancel()
            self._status(context, f"NRP {self._task.label}: cancelling...")
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        frac, msg = job.status
        context.window_manager.progress_update(int(frac * _PROGRESS_STEPS))
        if not job.done:
            self._status(context, f"NRP {self._task.label}: {100 * frac:.0f}% {msg}{self._estimate} (Esc cancels)")
            return {"PASS_THROUGH"}
        self._cleanup(context)
        if isinstance(job.error, NRPCancelled):
            return self._cancelled(context)
        if isinstance(job.error, NRPInputError):
            return self._fail(context, str(job.error))
        if job.error is not None:
            return self._internal(job.error)
        return self._finish(context, self._task, self._data, job.result)

    def cancel(self, context):  # Blender closes the window / file while running
        if getattr(self, "_job", None) is not None:
            self._job.cancel()
            self._cleanup(context)


class NRP_OT_match(_JobOperator, bpy.types.Operator):
    """Match the selected mesh(es) to the active mesh: dense vertex correspondence, written as nrp_* attributes"""

    bl_idname = "nrp.match"
    bl_label = "Match"
    task_class = MatchTask

    mode: EnumProperty(
        name="Mode", items=MODE_ITEMS, default="auto", description="Full or partial matching, or decide automatically"
    )

    def sync_from_scene(self, context):
        if not self.properties.is_property_set("mode"):
            self.mode = context.scene.nrp.mode

    def make_task(self, context):
        return MatchTask(mode=self.mode, cache=prefs.cache_dir(context))


class NRP_OT_find_parts(_JobOperator, bpy.types.Operator):
    """Find copies of the active (query) mesh in the other selected mesh(es); each part gets its own nrp_part id"""

    bl_idname = "nrp.find_parts"
    bl_label = "Find Parts"
    task_class = FindPartsTask

    k: IntProperty(name="Parts", default=0, min=0, max=64, description="How many parts to find (0 = automatic)")

    def sync_from_scene(self, context):
        if not self.properties.is_property_set("k"):
            self.k = context.scene.nrp.parts_k

    def make_task(self, context):
        return FindPartsTask(k=self.k, cache=prefs.cache_dir(context))


class NRP_OT_solve_puzzle(_JobOperator, bpy.types.Operator):
    """Assemble all selected pieces: pairwise overlaps and one global label per vertex (nrp_part)"""

    bl_idname = "nrp.solve_puzzle"
    bl_label = "Solve Puzzle"
    task_class = SolvePuzzleTask

    def make_task(self, context):
        return SolvePuzzleTask(cache=prefs.cache_dir(context))


# ---------------------------------------------------------------- small ops
def _selected_meshes(context) -> list:
    return [o for o in (context.selected_objects or []) if o.type == "MESH"]


class _TransferOperator(_JobOperator):
    """Shared by the Transfer operators: the active mesh is the source (see :mod:`.tasks.transfer`)."""

    all_matches: BoolProperty(
        name="All Matches",
        default=False,
        description="Send to every mesh matched to the active one (e.g. every part Find Parts found), selected or not",
    )
    precision: EnumProperty(
        name="Precision",
        items=PRECISION_ITEMS,
        default="surface",
        description="Interpolate at surface points, or copy matched vertices",
    )

    def sync_from_scene(self, context):
        s = context.scene.nrp
        for prop, setting in (("all_matches", "transfer_all_matches"), ("precision", "transfer_precision")):
            if not self.properties.is_property_set(prop):
                setattr(self, prop, getattr(s, setting))

    def core_options(self, context) -> dict:
        return {}

    def make_task(self, context):
        return self.task_class(
            all_matches=self.all_matches,
            precision=self.precision,
            cache=prefs.cache_dir(context),
            **self.core_options(context),
        )


class NRP_OT_transfer(_TransferOperator, bpy.types.Operator):
    """Carry a point attribute of the active mesh to the selected meshes matched to it (surface-point precision)"""

    bl_idname = "nrp.transfer"
    bl_label = "Transfer Attribute"
    task_class = AttributeTask

    attribute: StringProperty(
        name="Attribute",
        default="",
        description="Name of a POINT attribute (or a vertex group) on the source (active) mesh",
    )

    def sync_from_scene(self, context):
        super().sync_from_scene(context)
        if not self.properties.is_property_set("attribute"):
            self.attribute = context.scene.nrp.transfer_attribute

    def core_options(self, context):
        return {"attribute": self.attribute}

    def make_task(self, context):
        """A vertex group of that name when the source has no attribute of that name."""
        cls = task_for_attribute(context.active_object, self.attribute)
        if cls is VertexGroupsTask:
            return cls(
                all_matches=self.all_matches,
                precision=self.precision,
                cache=prefs.cache_dir(context),
                group=self.attribute,
            )
        return super().make_task(context)


class NRP_OT_transfer_vertex_groups(_TransferOperator, bpy.types.Operator):
    """Carry the active mesh's vertex groups (skin weights) by name to the selected meshes matched to it"""

    bl_idname = "nrp.transfer_vertex_groups"
    bl_label = "Transfer Vertex Groups"
    task_class = VertexGroupsTask

    group: StringProperty(
        name="Vertex Group", default="", description="Only this vertex group of the source (empty: every vertex group)"
    )

    def core_options(self, context):
        return {"group": self.group}


class NRP_OT_transfer_colors(_TransferOperator, bpy.types.Operator):
    """Carry the active mesh's colour attribute to the selected meshes matched to it"""

    bl_idname = "nrp.transfer_colors"
    bl_label = "Transfer Colours"
    task_class = ColorsTask

    color_name: StringProperty(
        name="Colour Attribute", default="", description="Colour attribute of the source (empty: its active one)"
    )

    def core_options(self, context):
        return {"color_name": self.color_name}


class NRP_OT_transfer_uvs(_TransferOperator, bpy.types.Operator):
    """Carry the active mesh's UV map to the selected meshes matched to it (seams kept per face)"""

    bl_idname = "nrp.transfer_uvs"
    bl_label = "Transfer UVs"
    task_class = UVsTask

    uv_name: StringProperty(name="UV Map", default="", description="UV map of the source (empty: its active one)")

    def core_options(self, context):
        return {"uv_name": self.uv_name}


class NRP_OT_transfer_texture(_TransferOperator, bpy.types.Operator):
    """Bake the active mesh's image texture into each matched mesh's own UV layout (a new image)"""

    bl_idname = "nrp.transfer_texture"
    bl_label = "Transfer Texture"
    task_class = TextureTask

    image_name: StringProperty(
        name="Image",
        default="",
        description="Image to transfer (empty: the first Image Texture of the source's material)",
    )
    uv_name: StringProperty(name="UV Map", default="", description="UV map of the source (empty: its active one)")
    size: IntProperty(name="Size", default=0, min=0, max=8192, description="Output image size (0 = the source image's)")

    def core_options(self, context):
        return {"image_name": self.image_name, "uv_name": self.uv_name, "size": self.size}


class NRP_OT_transfer_edit(_TransferOperator, bpy.types.Operator):
    """Carry the active mesh's shape key (an edit) to each matched mesh as a new shape key (or a displacement)"""

    bl_idname = "nrp.transfer_edit"
    bl_label = "Transfer Edit"
    task_class = EditTask

    shape_key: StringProperty(name="Shape Key", default="", description="Source shape key (empty: the active one)")
    output: EnumProperty(
        name="As",
        items=[
            ("SHAPE_KEY", "Shape Key", "A shape key of the same name on each target"),
            ("ATTRIBUTE", "Displacement", "An nrp_edit FLOAT_VECTOR point attribute"),
        ],
        default="SHAPE_KEY",
    )
    scale_by_size: BoolProperty(
        name="Scale to Size", default=False, description="Scale the edit by the local size ratio of target to source"
    )

    def core_options(self, context):
        return {"shape_key": self.shape_key, "output": self.output, "scale_by_size": self.scale_by_size}


class NRP_OT_deform(_JobOperator, bpy.types.Operator):
    """How each selected matched mesh moved into its partner: nrp_displacement and a heat-map colour attribute"""

    bl_idname = "nrp.deform"
    bl_label = "Deformation Report"
    task_class = DeformTask

    align: EnumProperty(
        name="Align",
        items=[
            ("none", "None", "Objects where they are"),
            ("rigid", "Rigid", "Best rotation and translation first"),
            ("similarity", "Similarity", "Also a uniform scale"),
        ],
        default="rigid",
    )
    tolerance: FloatProperty(
        name="Tolerance", default=0.0, min=0.0, description="Allowed displacement in scene units (0 = no verdict)"
    )

    def sync_from_scene(self, context):
        s = context.scene.nrp
        for prop, setting in (("align", "deform_align"), ("tolerance", "deform_tolerance")):
            if not self.properties.is_property_set(prop):
                setattr(self, prop, getattr(s, setting))

    def make_task(self, context):
        return DeformTask(align=self.align, tolerance=self.tolerance)


class NRP_OT_clear(bpy.types.Operator):
    """Remove the nrp_* attributes and properties from the selected meshes"""

    bl_idname = "nrp.clear"
    bl_label = "Clear"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("NRP works in Object Mode. Fix: press Tab to return to Object Mode")
            return False
        if not _selected_meshes(context):
            cls.poll_message_set("Nothing selected. Fix: select the mesh(es) to clear")
            return False
        return True

    def execute(self, context):
        obs = _selected_meshes(context)
        n = sum(mesh_io.clear_results(o, everything=True) for o in obs)
        self.report({"INFO"}, f"NRP Clear: removed {n} nrp attribute(s)/propert(ies) from {len(obs)} mesh(es)")
        return {"FINISHED"}


class NRP_OT_show_colors(bpy.types.Operator):
    """Toggle the 3D Viewport between attribute colours (nrp_color) and material colours in Solid view"""

    bl_idname = "nrp.show_colors"
    bl_label = "Show NRP Colours"
    bl_options = {"REGISTER"}

    def execute(self, context):
        spaces = viewport.view3d_spaces(context)
        if not spaces:
            self.report({"WARNING"}, "No 3D Viewport is open; nothing to switch")
            return {"CANCELLED"}
        show = not any(viewport.shows_attributes(s) for s in spaces)
        if show:
            viewport.show_attribute_shading(spaces)
            viewport.activate_color(_selected_meshes(context))
        else:
            for s in spaces:
                s.shading.color_type = "MATERIAL"
        self.report({"INFO"}, "Showing nrp_color" if show else "Showing material colours")
        return {"FINISHED"}


MATERIAL_NAME = viewport.MATERIAL_NAME
nrp_material = viewport.nrp_material  # a material that renders nrp_color (see viewport.py)


class NRP_OT_color_material(bpy.types.Operator):
    """Toggle a material on the selected meshes that shows nrp_color in Material Preview and renders"""

    bl_idname = "nrp.color_material"
    bl_label = "NRP Colour Material"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not _selected_meshes(context):
            cls.poll_message_set("Nothing selected. Fix: select the mesh(es) to show")
            return False
        return True

    def execute(self, context):
        obs = _selected_meshes(context)
        on = not all(viewport.has_material(o) for o in obs)
        if on:
            viewport.assign_material(obs)
        else:
            viewport.remove_material(obs)
        self.report({"INFO"}, "NRP colour material on" if on else "NRP colour material off")
        return {"FINISHED"}


CLASSES = (
    NRP_OT_match,
    NRP_OT_find_parts,
    NRP_OT_solve_puzzle,
    NRP_OT_transfer,
    NRP_OT_transfer_colors,
    NRP_OT_transfer_uvs,
    NRP_OT_transfer_texture,
    NRP_OT_transfer_edit,
    NRP_OT_transfer_vertex_groups,
    NRP_OT_deform,
    NRP_OT_clear,
    NRP_OT_show_colors,
    NRP_OT_color_material,
)


def register() -> None:
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister() -> None:
    for c in reversed(CLASSES):
        if c.is_registered:
            bpy.utils.unregister_class(c)
