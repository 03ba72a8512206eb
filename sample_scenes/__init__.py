"""Sample scenes we own: seeded, posed implicit creatures and hands with exact ground truth.

``sample_scenes.generate.generate(out_dir, seed, size)`` (``nrp make-samples``) writes
meshes, map files and ``scenes.json``; ``make_blend.py`` and ``render.py`` are bpy
scripts. See ``sample_scenes/README.md``. Nothing here imports bpy at import time.
"""
