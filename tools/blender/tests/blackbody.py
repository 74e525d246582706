"""Renders Cycles' Blackbody node for the given temperatures and prints its linear RGB as JSON.

    blender -b --factory-startup -P blackbody.py -- --out DIR T1 T2 ...

An orthographic camera looks at a plane filled by an Emission shader of strength 1 whose colour is
the Blackbody node at T; 4 x 4 pixels, 1 sample, Standard view, float EXR; the centre pixel is the
node's colour exactly (nothing else is in the scene). Prints one line `BLACKBODY {"T": [r, g, b]}`.
"""
import json
import os
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
out = os.path.abspath(argv[argv.index("--out") + 1])
temps = [float(t) for t in argv[argv.index("--out") + 2:]]
bpy.ops.wm.read_factory_settings(use_empty=True)
sc = bpy.context.scene
sc.render.engine = "CYCLES"
sc.cycles.samples = 1
sc.cycles.use_denoising = False
sc.render.resolution_x = sc.render.resolution_y = 4
sc.render.resolution_percentage = 100
sc.view_settings.view_transform = "Standard"
sc.view_settings.look = "None"
sc.view_settings.exposure = 0.0
sc.view_settings.gamma = 1.0
sc.render.image_settings.file_format = "OPEN_EXR"
sc.render.image_settings.color_depth = "32"
sc.world = bpy.data.worlds.new("black")
sc.world.color = (0, 0, 0)
bpy.ops.mesh.primitive_plane_add(size=10.0)
plane = bpy.context.active_object
mat = bpy.data.materials.new("bb")
mat.use_nodes = True
nt = mat.node_tree
nt.nodes.clear()
bb = nt.nodes.new("ShaderNodeBlackbody")
em = nt.nodes.new("ShaderNodeEmission")
em.inputs["Strength"].default_value = 1.0
o = nt.nodes.new("ShaderNodeOutputMaterial")
nt.links.new(bb.outputs[0], em.inputs["Color"])
nt.links.new(em.outputs[0], o.inputs["Surface"])
plane.data.materials.append(mat)
cam = bpy.data.cameras.new("c")
cam.type = "ORTHO"
cam.ortho_scale = 2.0
co = bpy.data.objects.new("c", cam)
co.location = (0, 0, 5)
sc.collection.objects.link(co)
sc.camera = co
res = {}
for t in temps:
    bb.inputs["Temperature"].default_value = t
    path = os.path.join(out, f"bb_{int(t)}.exr")
    sc.render.filepath = path
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(path)
    px = list(img.pixels)
    w = img.size[0]
    i = (2 * w + 2) * 4
    res[str(t)] = px[i:i + 3]
print("BLACKBODY " + json.dumps(res))
