"""Untuned Blender shots, built as a user would (issue 28), for comparing zonal with Cycles.

    blender -b --factory-startup -P tools/blender/shots/make_shot.py -- --variant V --out OUT

Each variant is the smoke box of docs/notes/2026-12-25-smoke-box.py (a 2 m box of Diffuse planes,
a 0.5 m Emission panel of strength 10 under the ceiling, a small cube emitter, a Quick Smoke
domain of 1.6 m at resolution 40, baked over frames 1-20; camera 128 x 128, 35 mm, looking into the
box), changed as its name says:

  quick-fire      quick_smoke(style='FIRE'): Blender's own material (Principled Volume, density 5,
                  Blackbody Intensity 1) untouched, and its Noise on (upres 2), baked with Bake All
  hand-fire       a FIRE flow, Noise off, the domain's material by hand: Emission (Strength =
                  Attribute "flame" x 20, colour (1, 0.35, 0.08)) + Volume Absorption (Density =
                  Attribute "density" x 5, colour black)
  coloured-smoke  Quick Smoke, its Principled Volume Color set to (0.2, 0.5, 0.9)
  small-light     the smoke box lit by a 0.1 m panel of the same power (strength 250)
  coloured-light  the smoke box with an orange panel (colour (1, 0.45, 0.1), strength 10)
  emissive-smoke  Quick Smoke, its Principled Volume Emission Strength set to 0.5 (a constant, not
                  linked) and Emission Color to (1, 0.5, 0.2): Cycles makes the domain's volume
                  bounds glow (whole 8^3-voxel blocks around the smoke, empty voxels included)
  blackbody-smoke Quick Smoke, its Principled Volume Blackbody Intensity 1 at Temperature 1500 K
                  with the Temperature Attribute emptied: the same bounds glow at 1500 K

Saves OUT/shot.blend (frame 20 current) and bakes into OUT/cache.
"""
import argparse
import math
import os
import sys

import bpy

VARIANTS = ("quick-fire", "hand-fire", "coloured-smoke", "small-light", "coloured-light", "emissive-smoke", "blackbody-smoke")
argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
p = argparse.ArgumentParser()
p.add_argument("--variant", required=True, choices=VARIANTS)
p.add_argument("--out", required=True)
p.add_argument("--frames", type=int, default=20, help="frames baked; the last is saved current (default 20)")
p.add_argument("--resolution", type=int, default=40, help="the domain's resolution (default 40)")
p.add_argument("--world", default="0,0,0", help="the world's colour R,G,B (default black: zonal has no environment light yet; Blender's own default is 0.05 grey)")
a = p.parse_args(argv)
out = os.path.abspath(a.out)
os.makedirs(out, exist_ok=True)
bpy.ops.wm.read_factory_settings()
sc = bpy.context.scene
sc.frame_start, sc.frame_end = 1, a.frames
sc.render.resolution_x = sc.render.resolution_y = 128
sc.render.resolution_percentage = 100
bpy.data.objects.remove(bpy.data.objects["Light"])
world = [float(x) for x in a.world.split(",")]
bg = sc.world.node_tree.nodes["Background"] if sc.world and sc.world.use_nodes else None
if bg is not None:
    bg.inputs["Color"].default_value = (*world, 1.0)
else:
    sc.world.color = world


def diffuse(name, rgb):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    nt.nodes.clear()
    d = nt.nodes.new("ShaderNodeBsdfDiffuse")
    d.inputs["Color"].default_value = (*rgb, 1.0)
    o = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(d.outputs[0], o.inputs["Surface"])
    return m


def plane(loc, rot, mat, size=2.0):
    bpy.ops.mesh.primitive_plane_add(size=size, location=loc, rotation=rot)
    o = bpy.context.active_object
    o.data.materials.append(mat)
    return o


white, red, green = diffuse("white", (0.7, 0.7, 0.7)), diffuse("red", (0.6, 0.06, 0.05)), diffuse("green", (0.12, 0.45, 0.1))
plane((0, 0, 0), (0, 0, 0), white)                       # floor
plane((0, 0, 2), (math.pi, 0, 0), white)                 # ceiling
plane((0, 1, 1), (math.pi / 2, 0, 0), white)             # back
plane((-1, 0, 1), (0, math.pi / 2, 0), red)              # left
plane((1, 0, 1), (0, -math.pi / 2, 0), green)            # right
em = bpy.data.materials.new("panel")
em.use_nodes = True
nt = em.node_tree
nt.nodes.clear()
e = nt.nodes.new("ShaderNodeEmission")
size, strength, colour = 0.5, 10.0, (1.0, 1.0, 1.0)
if a.variant == "small-light":
    size, strength = 0.1, 10.0 * (0.5 / 0.1) ** 2  # the same power: S A = 10 x 0.25 = 250 x 0.01
if a.variant == "coloured-light":
    colour = (1.0, 0.45, 0.1)
e.inputs["Strength"].default_value = strength
e.inputs["Color"].default_value = (*colour, 1.0)
o = nt.nodes.new("ShaderNodeOutputMaterial")
nt.links.new(e.outputs[0], o.inputs["Surface"])
plane((0, 0, 1.98), (math.pi, 0, 0), em, size=size)

cube = bpy.data.objects["Cube"]
cube.scale = (0.15, 0.15, 0.15)
cube.location = (0.0, 0.0, 0.3)
bpy.ops.object.select_all(action="DESELECT")
bpy.context.view_layer.objects.active = cube
cube.select_set(True)
fire = a.variant in ("quick-fire", "hand-fire")
bpy.ops.object.quick_smoke(style="FIRE" if fire else "SMOKE")
dom = bpy.data.objects["Smoke Domain"]
dom.location = (0.0, 0.0, 0.9)
dom.scale = (0.8, 0.8, 0.8)
ds = dom.modifiers["Fluid"].domain_settings
ds.resolution_max = a.resolution
ds.cache_type = "MODULAR"
ds.cache_data_format = "OPENVDB"
ds.cache_directory = os.path.join(out, "cache")
ds.cache_frame_start, ds.cache_frame_end = 1, a.frames
mat = dom.active_material
vol = mat.node_tree.nodes.get("Principled Volume")
if a.variant == "coloured-smoke":
    vol.inputs["Color"].default_value = (0.2, 0.5, 0.9, 1.0)
if a.variant == "emissive-smoke":
    vol.inputs["Emission Strength"].default_value = 0.5
    vol.inputs["Emission Color"].default_value = (1.0, 0.5, 0.2, 1.0)
if a.variant == "blackbody-smoke":
    vol.inputs["Blackbody Intensity"].default_value = 1.0
    vol.inputs["Temperature"].default_value = 1500.0
    vol.inputs["Temperature Attribute"].default_value = ""
if a.variant == "hand-fire":
    ds.use_noise = False
    nt = mat.node_tree
    nt.nodes.clear()
    out_node = nt.nodes.new("ShaderNodeOutputMaterial")
    def attr_times(name, k):
        at = nt.nodes.new("ShaderNodeAttribute")
        at.attribute_name = name
        mul = nt.nodes.new("ShaderNodeMath")
        mul.operation = "MULTIPLY"
        nt.links.new(at.outputs["Fac"], mul.inputs[0])
        mul.inputs[1].default_value = k
        return mul
    emis = nt.nodes.new("ShaderNodeEmission")
    emis.inputs["Color"].default_value = (1.0, 0.35, 0.08, 1.0)
    nt.links.new(attr_times("flame", 20.0).outputs[0], emis.inputs["Strength"])
    absn = nt.nodes.new("ShaderNodeVolumeAbsorption")
    absn.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    nt.links.new(attr_times("density", 5.0).outputs[0], absn.inputs["Density"])
    add = nt.nodes.new("ShaderNodeAddShader")
    nt.links.new(emis.outputs[0], add.inputs[0])
    nt.links.new(absn.outputs[0], add.inputs[1])
    nt.links.new(add.outputs[0], out_node.inputs["Volume"])

cam = bpy.data.objects["Camera"]
cam.location = (0.0, -3.6, 1.0)
cam.rotation_euler = (math.pi / 2, 0, 0)
cam.data.lens = 35.0
sc.camera = cam
sc.frame_set(1)
with bpy.context.temp_override(scene=sc, object=dom, active_object=dom, selected_objects=[dom]):
    if ds.use_noise:
        # Modular bake_noise after bake_data writes empty noise grids headless in Blender 3.4
        # (1411-byte files); "All" bakes both, as the Bake All button does.
        ds.cache_type = "ALL"
        r = bpy.ops.fluid.bake_all()
    else:
        r = bpy.ops.fluid.bake_data()
        if r == {"FINISHED"} and ds.use_noise:
            r = bpy.ops.fluid.bake_noise()
last = os.path.join(out, "cache", "data", "fluid_data_%04d.vdb" % a.frames)
if r != {"FINISHED"} or not os.path.isfile(last):
    print(f"make_shot: error: the bake failed ({r}, {last})", file=sys.stderr)
    sys.stdout.flush()
    os._exit(1)
print(f"make_shot: {a.variant}: baked frames 1-{a.frames} into {out}/cache (noise: {ds.use_noise})")
sc.frame_set(a.frames)
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "shot.blend"))
sys.stdout.flush()
sys.stderr.flush()
os._exit(0)  # Mantaflow may abort in its destructors at exit
