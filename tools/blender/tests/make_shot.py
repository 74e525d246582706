"""Builds the exporter's test shot (tests/blender.rs), headless in Blender 3.4 to 5.x.

    blender -b --factory-startup -P make_shot.py -- --out DIR [--fit AUTO|HORIZONTAL|VERTICAL]
        [--width 1920] [--height 1080] [--no-bake] [--no-smoke] [--domain-rot-deg 90] [--fire] [--noise]

Also runs under PyPI's bpy module: `python make_shot.py -- --out DIR --no-smoke` (its fluid bake
fails, see docs/blender.md). The factory scene (Cube, point Light, Camera) becomes: the Cube a smoke emitter (quick_smoke),
off-centre in a 6 x 4 x 6 m domain (24 x 16 x 24 cells of 0.25 m) rotated by 90 degrees about
Blender's up axis (z), baked over frames 1-3 into DIR/cache; an area light above it; the camera
a 35 mm lens with the given sensor fit and resolution, moving over frames 1-3 (keyframed location,
a Track To constraint on the domain). The point light stays (the exporter must list it as left
out). Saves DIR/shot.blend.
"""
import argparse
import math
import os
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
p = argparse.ArgumentParser()
p.add_argument("--out", required=True)
p.add_argument("--fit", default="AUTO")
p.add_argument("--width", type=int, default=1920)
p.add_argument("--height", type=int, default=1080)
p.add_argument("--no-bake", action="store_true", help="save without baking the domain")
p.add_argument("--no-smoke", action="store_true", help="no fluid at all (camera tests): the camera tracks the Cube")
p.add_argument("--domain-rot-deg", type=float, default=90.0, help="the domain's rotation about Blender's z (default 90)")
p.add_argument("--fire", action="store_true", help="quick_smoke(style='FIRE'), Noise off, flame ignition 1.2 and maximum temperature 2.6 (not Blender's 1.5, 3.0)")
p.add_argument("--noise", action="store_true", help="Noise on (upres 2), baked with Bake All")
a = p.parse_args(argv)
out = os.path.abspath(a.out)
os.makedirs(out, exist_ok=True)
bpy.ops.wm.read_factory_settings()  # the same start under `blender --factory-startup` and PyPI's bpy

sc = bpy.context.scene
sc.frame_start, sc.frame_end = 1, 3
sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = a.width, a.height, 100

cube = bpy.data.objects["Cube"]
cube.scale = (0.5, 0.5, 0.5)
cube.location = (1.2, -1.5, 0.3)
bpy.ops.object.select_all(action="DESELECT")
bpy.context.view_layer.objects.active = cube
cube.select_set(True)
if a.no_smoke:
    dom = cube
    # Extras for the conversion checks: an emissive plane (Emission shader, strength 2, colour
    # (1, 0.5, 0.25)) at Blender z = -3, an object hidden from render and a text object (both
    # must be listed as left out).
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(0.0, 0.0, -3.0))
    glow = bpy.context.active_object
    glow.name = "Glow"
    mat = bpy.data.materials.new("Glow")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (1.0, 0.5, 0.25, 1.0)
    em.inputs["Strength"].default_value = 2.0
    out_node = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(em.outputs["Emission"], out_node.inputs["Surface"])
    glow.data.materials.append(mat)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.2, location=(0.0, 0.0, 3.0))
    bpy.context.active_object.name = "Hidden"
    bpy.context.active_object.hide_render = True
    bpy.ops.object.text_add(location=(0.0, 2.0, 0.0))
    bpy.context.active_object.name = "Text"
else:
    bpy.ops.object.quick_smoke(style="FIRE" if a.fire else "SMOKE")
    dom = bpy.data.objects["Smoke Domain"]
    dom.location = (0.5, 0.25, 2.5)
    dom.scale = (3.0, 2.0, 3.0)  # 6 x 4 x 6 m: 24 x 16 x 24 cells of 0.25 m
    dom.rotation_euler = (0.0, 0.0, math.radians(a.domain_rot_deg))
    ds = dom.modifiers["Fluid"].domain_settings
    ds.resolution_max = 24
    ds.cache_type = "MODULAR"
    ds.cache_data_format = "OPENVDB"
    ds.cache_directory = os.path.join(out, "cache")
    ds.cache_frame_start, ds.cache_frame_end = 1, 3
    ds.use_noise = a.noise
    if a.fire:
        ds.flame_ignition, ds.flame_max_temp = 1.2, 2.6

bpy.ops.object.light_add(type="AREA", location=(0.5, 0.25, 6.0))
area = bpy.context.active_object
area.name = "Area"
area.data.shape = "RECTANGLE"
area.data.size, area.data.size_y = 2.0, 1.0
area.data.energy = 2000.0

cam = bpy.data.objects["Camera"]
cam.data.lens = 35.0
cam.data.sensor_fit = a.fit
for f, loc in ((1, (12.0, -10.0, 6.0)), (2, (13.0, -8.0, 7.0)), (3, (14.0, -6.0, 8.0))):
    cam.location = loc
    cam.keyframe_insert("location", frame=f)
t = cam.constraints.new("TRACK_TO")
t.target = dom
t.track_axis, t.up_axis = "TRACK_NEGATIVE_Z", "UP_Y"
sc.camera = cam
sc.frame_set(1)

if not (a.no_bake or a.no_smoke):
    with bpy.context.temp_override(scene=sc, object=dom, active_object=dom, selected_objects=[dom]):
        if a.noise:
            ds.cache_type = "ALL"  # modular Bake Noise writes empty noise grids headless (3.4)
            r = bpy.ops.fluid.bake_all()
        else:
            r = bpy.ops.fluid.bake_data()
    sub = "noise/fluid_noise_0002.vdb" if a.noise else "data/fluid_data_0002.vdb"
    if r != {"FINISHED"} or not os.path.isfile(os.path.join(out, "cache", sub)):
        print(f"make_shot: error: the bake failed ({r})", file=sys.stderr)
        sys.stdout.flush()
        os._exit(1)
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "shot.blend"))
sys.stdout.flush()
sys.stderr.flush()
os._exit(0)  # Mantaflow may abort in its destructors at exit
