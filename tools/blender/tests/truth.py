"""What Blender itself says about a shot, for tests/blender.rs (independent of zonal_export.py).

    blender -b shot.blend -P truth.py -- --out truth.json [--frame 2] [--vacuum-below 1e-4]
    python truth.py -- --blend shot.blend --out truth.json        (PyPI's bpy module)

Writes, in zonal's y-up frame (x, z, -y of Blender's):
- "frames": per frame of the range, the vertical and horizontal field of view from the camera's
  view frame (Camera.view_frame: the sensor-fit rules as Blender applies them), and the render size;
- "domain": the fluid domain's world box (its mesh's 8 corners through matrix_world), and for
  --frame, its cells (Blender's density_grid: cell i spans lo + [i, i + 1] cell_size in object
  space) with density > 0 and >= --vacuum-below: counts and the world box of the latter (with
  Noise, density_grid is the upres grid, resolution x noise_scale cells per axis);
- "corners_px": the domain's 8 world corners projected by Blender's camera at --frame
  (world_to_camera_view), in pixels of the full render size, x right and y down from the top left.
"""
import argparse
import json
import math
import os
import sys

import bpy
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
p = argparse.ArgumentParser()
p.add_argument("--out", required=True)
p.add_argument("--frame", type=int, default=2)
p.add_argument("--vacuum-below", type=float, default=1e-4)
p.add_argument("--blend", default=None, help="open this .blend first (Blender as a Python module)")
a = p.parse_args(argv)
if a.blend:
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(a.blend))


def yup(v):
    return [v[0], v[2], -v[1]]


sc = bpy.context.scene
cam = sc.camera
r = sc.render
W, H = r.resolution_x * r.resolution_percentage // 100, r.resolution_y * r.resolution_percentage // 100
frames = []
for f in range(sc.frame_start, sc.frame_end + 1):
    sc.frame_set(f)
    vf = cam.data.view_frame(scene=sc)  # 4 corners at z = -d in camera space
    d = -vf[0].z
    hy = max(abs(v.y) for v in vf)
    hx = max(abs(v.x) for v in vf)
    frames.append({"frame": f, "vfov_deg": 2 * math.degrees(math.atan(hy / d)), "hfov_deg": 2 * math.degrees(math.atan(hx / d)),
                   "eye": yup(cam.matrix_world.translation), "width": W, "height": H, "sensor_fit": cam.data.sensor_fit})
out = {"frames": frames}

doms = [o for o in sc.objects if any(m.type == "FLUID" and m.fluid_type == "DOMAIN" for m in o.modifiers)]
if doms:
    dom = doms[0]
    sc.frame_set(a.frame)
    mw = dom.matrix_world
    vs = [v.co for v in dom.data.vertices]
    lo = Vector([min(v[i] for v in vs) for i in range(3)])
    hi = Vector([max(v[i] for v in vs) for i in range(3)])
    corners = [mw @ Vector((x, y, z)) for x in (lo.x, hi.x) for y in (lo.y, hi.y) for z in (lo.z, hi.z)]
    wc = [yup(c) for c in corners]
    box = [[min(c[i] for c in wc) for i in range(3)], [max(c[i] for c in wc) for i in range(3)]]
    dg = bpy.context.evaluated_depsgraph_get()
    ds = dom.evaluated_get(dg).modifiers["Fluid"].domain_settings
    res = list(ds.domain_resolution)
    dens = list(ds.density_grid)
    if ds.use_noise and len(dens) != res[0] * res[1] * res[2]:
        res = [r * ds.noise_scale for r in res]  # density_grid is the upres grid then
    assert len(dens) == res[0] * res[1] * res[2], (len(dens), res)
    cell = [(hi[i] - lo[i]) / res[i] for i in range(3)]
    nonzero = kept = 0
    ilo, ihi = [1 << 30] * 3, [-1] * 3
    for n, v in enumerate(dens):
        if v > 0:
            nonzero += 1
        if v >= a.vacuum_below:
            kept += 1
            ijk = (n % res[0], (n // res[0]) % res[1], n // (res[0] * res[1]))
            for i in range(3):
                ilo[i] = min(ilo[i], ijk[i])
                ihi[i] = max(ihi[i], ijk[i])
    kept_corners = [yup(mw @ Vector((lo.x + (ilo[0] if sx == 0 else ihi[0] + 1) * cell[0], lo.y + (ilo[1] if sy == 0 else ihi[1] + 1) * cell[1], lo.z + (ilo[2] if sz == 0 else ihi[2] + 1) * cell[2]))) for sx in (0, 1) for sy in (0, 1) for sz in (0, 1)]
    kbox = [[min(c[i] for c in kept_corners) for i in range(3)], [max(c[i] for c in kept_corners) for i in range(3)]]
    cam_px = []
    for c in corners:
        q = world_to_camera_view(sc, cam, c)
        cam_px.append([q.x * W, (1.0 - q.y) * H])
    out["domain"] = {"name": dom.name, "world_box": box, "world_corners": wc, "resolution": res, "voxel": (mw.to_3x3().col[0] * cell[0]).length,
                     "cells_nonzero": nonzero, "cells_kept": kept, "kept_world_box": kbox, "kept_world_corners": kept_corners,
                     "frame": a.frame}
    out["corners_px"] = cam_px
    kept_px = []
    for c in kept_corners:
        q = world_to_camera_view(sc, cam, Vector((c[0], -c[2], c[1])))
        kept_px.append([q.x * W, (1.0 - q.y) * H])
    out["kept_corners_px"] = kept_px
with open(a.out, "w") as fh:
    json.dump(out, fh, indent=1)
sys.stdout.flush()
os._exit(0)
