"""Runs zonal_export.py as the add-on a user installs: File > Export > zonal scene.

    blender -b shot.blend -P addon.py -- --out DIR/scene.json [--patch-size M] [--no-camera]

Imports tools/blender/zonal_export.py as a module (as Blender's add-on loader does), registers it,
checks that its operator is in File > Export, and runs it (bpy.ops.export_scene.zonal). With
--no-camera the scene's camera is unset first, so the export must fail with the exporter's own
message. Prints `ADDON menu=... result=...` and, on failure, `ADDON error=...`.
"""
import importlib.util
import os
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
out = argv[argv.index("--out") + 1]
patch = float(argv[argv.index("--patch-size") + 1]) if "--patch-size" in argv else 0.1
here = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location("zonal_export", os.path.join(here, "..", "zonal_export.py"))
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
mod.register()
menu = mod.menu_export in bpy.types.TOPBAR_MT_file_export._dyn_ui_initialize()
if "--no-camera" in argv:
    bpy.context.scene.camera = None
try:
    r = bpy.ops.export_scene.zonal(filepath=os.path.abspath(out), patch_size=patch)
    print(f"ADDON menu={menu} result={sorted(r)}")
except RuntimeError as e:
    print(f"ADDON menu={menu} result=['CANCELLED']")
    print(f"ADDON error={str(e).strip()}")
mod.unregister()
