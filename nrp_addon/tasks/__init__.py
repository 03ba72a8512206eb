"""What each operator does, one module per job, all under one protocol (:mod:`.base`).

``read(context)`` on the main thread turns the Blender objects into plain data;
``compute(data, progress)`` in a worker thread (or a child process) calls nrp_core only;
``apply(context, data, result)`` on the main thread writes the result, all or nothing.

Modules: :mod:`.base` (the protocol, :class:`~.base.Summary`, starting a job),
:mod:`.core_call` (the call into nrp_core and its cache), :mod:`.common` (selection, reading
meshes, writing ``nrp_*`` results), :mod:`.match`, :mod:`.parts`, :mod:`.puzzle`,
:mod:`.transfer` (what every transfer shares), :mod:`.fields` (colours, attributes),
:mod:`.vertex_groups`, :mod:`.uvs`, :mod:`.texture`, :mod:`.shape_keys` (Transfer Edit),
:mod:`.deform` (the Deformation Report).

The package imports none of them itself: import the module a task lives in.
"""
