"""Emission-only probe of Cycles volume bounds (docs/notes/2026-12-25-blender-shots.md, emissive-smoke).

    blender -b SHOT.blend -P docs/notes/2026-12-25-bounds-probe.py -- top|side OUT.exr SPP

Hides everything but the domain, sets density 0.001 and Emission Strength 1 (white), and renders an
orthographic 400 x 400 view over 2 m from the top or the side: a pixel reads the length (m) of its
ray inside the bounds. docs/notes/2026-12-25-bounds-probe-fit.py compares it with the blocks.
"""
import bpy, sys, math
view, out, spp = sys.argv[-3], sys.argv[-2], int(sys.argv[-1])
sc = bpy.context.scene
sc.frame_set(20)
for o in sc.objects:
    if o.name not in ("Smoke Domain", "Camera"):
        o.hide_render = True
dom = bpy.data.objects["Smoke Domain"]
vol = dom.active_material.node_tree.nodes["Principled Volume"]
vol.inputs["Density"].default_value = 0.001
vol.inputs["Emission Strength"].default_value = 1.0
vol.inputs["Emission Color"].default_value = (1, 1, 1, 1)
cam = bpy.data.objects["Camera"]
cam.data.type = "ORTHO"
cam.data.ortho_scale = 2.0
if view == "top":
    cam.location = (0, 0, 5); cam.rotation_euler = (0, 0, 0)
else:
    cam.location = (0, -5, 0.9); cam.rotation_euler = (math.pi / 2, 0, 0)
sc.render.resolution_x = sc.render.resolution_y = 400
sc.render.engine = "CYCLES"
cy = sc.cycles
cy.samples = spp
cy.use_adaptive_sampling = False
cy.use_denoising = False
cy.pixel_filter_type = "BOX"; cy.filter_width = 1.0
sc.view_settings.view_transform = "Standard"
sc.render.image_settings.file_format = "OPEN_EXR"; sc.render.image_settings.color_depth = "32"
sc.render.filepath = out
bpy.ops.render.render(write_still=True)
