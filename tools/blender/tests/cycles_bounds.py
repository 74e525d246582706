"""Cycles' volume bounds of a test shot's fluid domain, from Blender's own grids, for tests/blender.rs.

    blender -b shot.blend -P cycles_bounds.py -- --out bounds.json --frame 2 --attributes density,temperature

Cycles (intern/cycles/scene/volume.cpp, Blender 3.4) loads each voxel attribute the domain's shader
reads as a dense grid of the domain's cells (Blender's `<attribute>_grid`, x fastest), keeps the
voxels whose absolute value is above the domain's Empty Space (`clipping`), unites them, dilates
them `--padding` times to face neighbours (1 for Linear interpolation) and meshes the OpenVDB leaf
nodes, blocks of 8^3 cells from cell 0, that hold a voxel. Writes {"blocks": [[i, j, k], ...],
"seeds": n, "clipping": c, "world_box": [min, max]} (the blocks sorted; the box of the blocks in
zonal's y-up world, from the domain's cells).
"""
import argparse
import json
import struct
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
p = argparse.ArgumentParser()
p.add_argument("--out", required=True)
p.add_argument("--frame", type=int, default=2)
p.add_argument("--attributes", required=True, help="Cycles attribute names, comma-separated (density, flame, temperature)")
p.add_argument("--padding", type=int, default=1)
a = p.parse_args(argv)
sc = bpy.context.scene
sc.frame_set(a.frame)
dom = next(o for o in sc.objects if any(m.type == "FLUID" and m.fluid_type == "DOMAIN" for m in o.modifiers))
dg = bpy.context.evaluated_depsgraph_get()
ds = dom.evaluated_get(dg).modifiers["Fluid"].domain_settings
res = list(ds.domain_resolution)
if ds.use_noise:
    res = [r * ds.noise_scale for r in res]
nx, ny, nz = res
clip = struct.unpack("f", struct.pack("f", ds.clipping))[0]
seeds = set()
for attr in a.attributes.split(","):
    values = list(getattr(ds, attr + "_grid"))
    assert len(values) == nx * ny * nz, (attr, len(values), res)
    for i, v in enumerate(values):
        if abs(v) > clip:
            seeds.add((i % nx, (i // nx) % ny, i // (nx * ny)))
cells = set(seeds)
for _ in range(a.padding):
    cells |= {(x + dx, y + dy, z + dz) for (x, y, z) in cells for dx, dy, dz in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))}
blocks = sorted({(x // 8, y // 8, z // 8) for (x, y, z) in cells})
# The blocks' world box in zonal's frame (x, z, -y): Blender's cell i spans lo + [i, i + 1] cell.
from mathutils import Vector
vs = [v.co for v in dom.data.vertices]
lo = [min(v[i] for v in vs) for i in range(3)]
cell = [(max(v[i] for v in vs) - lo[i]) / res[i] for i in range(3)]
corners = []
for b in blocks:
    for c in range(8):
        k = [b[i] + ((c >> i) & 1) for i in range(3)]
        w = dom.matrix_world @ Vector([lo[i] + 8 * k[i] * cell[i] for i in range(3)])
        corners.append((w.x, w.z, -w.y))
box = [[min(c[i] for c in corners) for i in range(3)], [max(c[i] for c in corners) for i in range(3)]]
with open(a.out, "w") as fh:
    json.dump({"blocks": blocks, "seeds": len(seeds), "clipping": clip, "resolution": res, "world_box": box}, fh)
print(f"cycles_bounds: {len(seeds)} seed cells, {len(blocks)} blocks")
sys.stdout.flush()
