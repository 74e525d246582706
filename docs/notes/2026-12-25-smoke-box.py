# An untuned Blender shot: a 2 m box of Diffuse planes, a 0.5 m emissive panel under the ceiling,
# a Quick Smoke domain at resolution 40 (Principled Volume density 5, as Quick Smoke sets it), baked
# over 20 frames; camera 128 x 128 looking into the box. Saves OUT/shot.blend.
import bpy, math, os, sys
out = os.path.abspath(sys.argv[sys.argv.index("--") + 1])
os.makedirs(out, exist_ok=True)
bpy.ops.wm.read_factory_settings()
sc = bpy.context.scene
sc.frame_start, sc.frame_end = 1, 20
sc.render.resolution_x = sc.render.resolution_y = 128
sc.render.resolution_percentage = 100
for o in list(bpy.data.objects):
    if o.name in ("Light",):
        bpy.data.objects.remove(o)
def diffuse(name, rgb):
    m = bpy.data.materials.new(name); m.use_nodes = True
    nt = m.node_tree; nt.nodes.clear()
    d = nt.nodes.new("ShaderNodeBsdfDiffuse"); d.inputs["Color"].default_value = (*rgb, 1.0)
    o = nt.nodes.new("ShaderNodeOutputMaterial"); nt.links.new(d.outputs[0], o.inputs["Surface"])
    return m
white, red, green = diffuse("white", (0.7, 0.7, 0.7)), diffuse("red", (0.6, 0.06, 0.05)), diffuse("green", (0.12, 0.45, 0.1))
def plane(loc, rot, mat, size=2.0):
    bpy.ops.mesh.primitive_plane_add(size=size, location=loc, rotation=rot)
    p = bpy.context.active_object; p.data.materials.append(mat); return p
plane((0, 0, 0), (0, 0, 0), white)                       # floor
plane((0, 0, 2), (math.pi, 0, 0), white)                 # ceiling
plane((0, 1, 1), (math.pi / 2, 0, 0), white)             # back
plane((-1, 0, 1), (0, math.pi / 2, 0), red)              # left
plane((1, 0, 1), (0, -math.pi / 2, 0), green)            # right
em = bpy.data.materials.new("panel"); em.use_nodes = True
nt = em.node_tree; nt.nodes.clear()
e = nt.nodes.new("ShaderNodeEmission"); e.inputs["Strength"].default_value = 10.0
o = nt.nodes.new("ShaderNodeOutputMaterial"); nt.links.new(e.outputs[0], o.inputs["Surface"])
plane((0, 0, 1.98), (math.pi, 0, 0), em, size=0.5)
cube = bpy.data.objects["Cube"]
cube.scale = (0.15, 0.15, 0.15); cube.location = (0.0, 0.0, 0.3)
bpy.ops.object.select_all(action="DESELECT")
bpy.context.view_layer.objects.active = cube; cube.select_set(True)
bpy.ops.object.quick_smoke()
dom = bpy.data.objects["Smoke Domain"]
dom.location = (0.0, 0.0, 0.9); dom.scale = (0.8, 0.8, 0.8)
ds = dom.modifiers["Fluid"].domain_settings
ds.resolution_max = 40
ds.cache_type = "MODULAR"; ds.cache_data_format = "OPENVDB"
ds.cache_directory = os.path.join(out, "cache")
ds.cache_frame_start, ds.cache_frame_end = 1, 20
cam = bpy.data.objects["Camera"]
cam.location = (0.0, -3.6, 1.0); cam.rotation_euler = (math.pi / 2, 0, 0); cam.data.lens = 35.0
sc.camera = cam
sc.frame_set(1)
with bpy.context.temp_override(scene=sc, object=dom, active_object=dom, selected_objects=[dom]):
    r = bpy.ops.fluid.bake_data()
print("bake:", r)
sc.frame_set(20)
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "shot.blend"))
sys.stdout.flush(); os._exit(0)
