"""Export a Blender shot as a zonal scene (runs inside Blender 3.4 to 5.x, headless).

    blender -b shot.blend -P tools/blender/zonal_export.py -- --out DIR/scene.json [--frame N]
        [--blend shot.blend] [--patch-size M] [--zone-size M] [--rays-per-element N] [--resolution-percent P]

Writes into DIR: scene.json (schemas/scene.schema.json), one OBJ per mesh object and material
slot, the fluid caches of frame N (copied), and <camera>.json, the active camera over the frame
range as a camera-path file (schemas/camera-path.schema.json; path frame k is Blender frame
frame_start + k). docs/blender.md states every conversion; in short:

- Blender is z-up, zonal y-up: zonal (x, y, z) = Blender (x, z, -y).
- Meshes: the evaluated mesh (modifiers applied), world transform applied, triangulated, one OBJ
  per material slot, two-sided (Cycles shades both sides). Reflectance per band = the material's
  diffuse colour (Principled BSDF "Base Color", Diffuse BSDF "Color", or the viewport colour
  without nodes), linear RGB, as R, G, B.
- Emission: an area light of power P watts (colour c, world area A) emits E = P c / A W/m^2
  from its front (local -Z) face (Cycles: radiance P / (pi A)). An emissive material of strength
  S (colour c) emits radiance S c, so E = pi S c W/m^2 from both sides.
- Fluid domains (gas, OpenVDB cache): the cache file of frame N (with Noise, the noise cache's
  upres grids, as Cycles renders); the volume shader as Cycles computes it: a Principled Volume
  (density -> Kt = rho * density, per band rho (c + (1 - c)(1 - sqrt(a))) with its Color c and
  Absorption Color a; albedo c / (c + (1 - c)(1 - sqrt(a))); Emission Strength x Emission Color ->
  "radiance"; Blackbody Intensity -> "blackbody", its temperature from the flame grid with the
  domain's ignition and maximum temperature), or Volume Absorption, Volume Scatter and Emission
  nodes joined by Add Shader, each Density or Strength a constant or an Attribute node ('density',
  'flame') times a constant.
  Placement: the cache's voxel i is centred at i h (its grid transform), Blender's cell i spans
  [i h, (i + 1) h] from the domain's corner, so local (0, 0, 0) goes to the corner plus half a
  cell; only rotations by multiples of 90 degrees keep zones axis-aligned, others are refused.

Anything it cannot export is an error naming the object (exit 2); objects zonal has no
counterpart for (point, sun and spot lights, curves, text, ...) are left out, each listed on stderr
and in the scene's "description". Nothing is written until everything has been checked, and the
scene file is written last (via a temporary file and a rename).
"""

import argparse
import json
import math
import os
import shutil
import sys

import bpy

# As an add-on (Edit > Preferences > Add-ons > Install..., this file): File > Export > zonal scene.
bl_info = {
    "name": "zonal scene",
    "description": "Export the scene for zonal (global illumination with participating media)",
    "blender": (3, 4, 0),
    "location": "File > Export > zonal scene (.json)",
    "category": "Import-Export",
}

PROG = "zonal_export"
BANDS = ["R", "G", "B"]


class ExportError(Exception):
    """An export error: printed as one line, exit code 2."""


def info(msg):
    print(f"[info] {PROG}: {msg}", file=sys.stderr, flush=True)


def warn(msg):
    print(f"[warn] {PROG}: {msg}", file=sys.stderr, flush=True)


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog=PROG, description="Export the open .blend as a zonal scene.")
    p.add_argument("--out", required=True, help="the scene file to write, DIR/scene.json (DIR is made)")
    p.add_argument("--blend", default=None, help="open this .blend first (for Blender as a Python module, `python zonal_export.py -- --blend shot.blend ...`)")
    p.add_argument("--frame", type=int, default=None, help="the frame whose meshes and fluid caches are exported (default: the current frame)")
    p.add_argument("--patch-size", type=float, default=0.1, help="discretisation.patch_size (m, default 0.1)")
    p.add_argument("--zone-size", type=float, default=None, help="discretisation.zone_size (m; default: the finest domain's simulation cell, its voxel or, with Noise, its voxel x noise scale; else 0.1)")
    p.add_argument("--rays-per-element", type=int, default=None, help="discretisation.formfactors.rays_per_element (default: zonal's)")
    p.add_argument("--resolution-percent", type=float, default=None, help="image size in percent of the render resolution (default: the scene's Resolution %%)")
    p.add_argument("--vacuum-below", type=float, default=1e-4, help="density below this is vacuum (default 1e-4)")
    return checked(p.parse_args(argv))


def checked(a):
    """The options `a` (command line or add-on), checked."""
    for name in ("patch_size", "zone_size", "vacuum_below"):
        v = getattr(a, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ExportError(f"--{name.replace('_', '-')} {v}: must be a positive number")
    return a


# ---------------------------------------------------------------- coordinates

def to_y_up(v):
    """Blender (x, y, z), z up -> zonal (x, z, -y), y up."""
    return [float(v[0]), float(v[2]), -float(v[1])]


def snap(x, eps=1e-9):
    """Rounds away float noise (cos 90 deg = 6e-17) so that axis tests are exact."""
    r = round(x)
    if abs(x - r) < eps:
        return float(r)
    return float(x)


def num(x):
    """A JSON number with the float noise of Blender's float32 matrices rounded off."""
    v = round(float(x), 9)
    return 0.0 if v == 0 else v


def vec(v):
    return [num(c) for c in v]


# ---------------------------------------------------------------- materials

def socket(node, *names):
    for n in names:
        s = node.inputs.get(n)
        if s is not None:
            return s
    return None


def linked_from(sock):
    return sock.links[0].from_node if sock is not None and sock.is_linked else None


def output_node(mat):
    nt = getattr(mat, "node_tree", None)
    # Blender 5 always uses nodes (use_nodes is deprecated there); before, it is a switch.
    if nt is None or (bpy.app.version < (5, 0, 0) and not mat.use_nodes):
        return None, None
    outs = [n for n in nt.nodes if n.type == "OUTPUT_MATERIAL"]
    active = [n for n in outs if getattr(n, "is_active_output", False)]
    return nt, (active or outs or [None])[0]


def constant_colour(sock, what):
    if sock is None:
        return None
    if sock.is_linked:
        raise ExportError(f"{what} is driven by a node ({linked_from(sock).bl_idname}): only a constant colour can be exported; bake it to a constant or unlink it")
    v = sock.default_value
    return [float(v[0]), float(v[1]), float(v[2])] if hasattr(v, "__len__") else [float(v)] * 3


def constant_value(sock, what):
    if sock is None:
        return None
    if sock.is_linked:
        raise ExportError(f"{what} is driven by a node ({linked_from(sock).bl_idname}): only a constant can be exported; unlink it")
    return float(sock.default_value)


def surface_material(mat, owner):
    """(reflectance [R, G, B], emission [R, G, B] in W/m^2) of a surface material."""
    if mat is None:
        return [0.8] * 3, [0.0] * 3  # Blender's default grey for a slot without a material
    what = f"object '{owner}', material '{mat.name}'"
    nt, out = output_node(mat)
    if out is None:
        c = list(mat.diffuse_color)[:3]
        return c, [0.0] * 3
    shader = linked_from(out.inputs.get("Surface"))
    if shader is None:
        return [0.0] * 3, [0.0] * 3  # no surface shader: Cycles renders it black
    if shader.type == "BSDF_PRINCIPLED":
        refl = constant_colour(socket(shader, "Base Color"), f"{what}: Base Color")
        ecol = constant_colour(socket(shader, "Emission Color", "Emission"), f"{what}: Emission Color") or [0.0] * 3
        es = constant_value(socket(shader, "Emission Strength"), f"{what}: Emission Strength")
        es = 1.0 if es is None else es
        return refl, [math.pi * es * c for c in ecol]
    if shader.type == "BSDF_DIFFUSE":
        return constant_colour(socket(shader, "Color"), f"{what}: Color"), [0.0] * 3
    if shader.type == "EMISSION":
        c = constant_colour(socket(shader, "Color"), f"{what}: Color")
        s = constant_value(socket(shader, "Strength"), f"{what}: Strength")
        return [0.0] * 3, [math.pi * s * x for x in c]
    raise ExportError(f"{what}: its surface shader is a {shader.bl_idname}; zonal surfaces are ideally diffuse: use a Principled BSDF, Diffuse BSDF or Emission shader")


def check_reflectance(refl, what):
    for i, r in enumerate(refl):
        if not (0.0 <= r < 1.0):
            raise ExportError(f"{what}: reflectance {r} in band {BANDS[i]} is outside [0, 1): lower the diffuse colour below 1")
    return refl


SIGMA_NOTE = "radiance = 5.670373e-8 * 1e-6 / pi * mix(1, T^4, b) * colour(T) * tint"


class Grids:
    """The grids Cycles sees as a fluid domain's attributes: Cycles attribute name -> cache grid.

    With Noise, Cycles' `density` and `flame` are the upres grids (`density_noise`, `flame_noise`
    in the noise cache). Cycles' `temperature` is no cache grid: Blender makes it from the flame
    grid, ignition + flame (max_temp - ignition) where flame > 0.01, else 0 (rna_fluid.c); the
    cache's own `temperature` grid is the simulation's heat, which no attribute name here maps to.
    """

    def __init__(self, names, noise, ds):
        self.names, self.noise, self.ds = names, noise, ds

    def grid(self, attr):
        g = attr + "_noise" if self.noise else attr
        return g if attr in ("density", "flame") and g in self.names else None


def f32(x):
    """A float32 setting as the decimal it was typed as (1.2, not 1.2000000477)."""
    return float(f"{float(x):.7g}")


def scalar(sock, grids, what):
    """A scalar input as (Cycles attribute or None, factor): a constant, an Attribute node (its
    Fac), or a Math Multiply of such by a constant, possibly nested. Refuses anything else."""
    if sock is None:
        return None, 0.0
    if not sock.is_linked:
        return None, f32(sock.default_value)
    node = sock.links[0].from_node
    if node.type == "ATTRIBUTE":
        if sock.links[0].from_socket.name not in ("Fac", "Color"):
            raise ExportError(f"{what} comes from the Attribute node's {sock.links[0].from_socket.name} output: only its Fac (the grid value) can be exported; link Fac instead")
        name = node.attribute_name
        if getattr(node, "attribute_type", "GEOMETRY") != "GEOMETRY" or grids.grid(name) is None:
            have = sorted(a for a in ("density", "flame") if grids.grid(a))
            raise ExportError(f"{what} comes from Attribute '{name}' ({getattr(node, 'attribute_type', 'GEOMETRY')}), which is not a grid zonal can map (it maps the domain's {have}): use Attribute 'density' or 'flame', or unlink it")
        return name, 1.0
    if node.type == "MATH" and node.operation == "MULTIPLY" and not node.use_clamp:
        parts = [scalar(i, grids, what) for i in list(node.inputs)[:2]]
        attrs = [a for a, _ in parts if a is not None]
        if len(attrs) > 1:
            raise ExportError(f"{what} multiplies two grids ({attrs}): zonal maps one grid times a constant; multiply one Attribute by a constant")
        return (attrs[0] if attrs else None), parts[0][1] * parts[1][1]
    kind = node.bl_idname + (f" {node.operation}" if node.type == "MATH" else "") + (" with Clamp" if node.type == "MATH" and node.use_clamp else "")
    raise ExportError(f"{what} is driven by a {kind} node: zonal maps only a constant, an Attribute node ('density' or 'flame') or a Math Multiply of one by a constant; bake the field into the domain's grids or unlink it")


class Volume:
    """What a domain's volume shader makes: extinction and scattering (one grid times per-band
    constants), radiance per unit length (W m^-3 sr^-1, not times density) and blackbody."""

    def __init__(self, owner, grids):
        self.owner, self.grids = owner, grids
        self.ka, self.ks = {}, {}  # Cycles attribute -> per-band factor
        self.rad = {}
        self.blackbody = None
        # Constant emission (radiance per band): Cycles fills its volume bounds with it.
        self.bounds_rad = [0.0] * 3
        self.bounds_bb = None  # a constant-temperature blackbody there, likewise
        self.bounds_what = []
        # The Cycles attributes the shader reads (PrincipledVolumeNode::attributes, Attribute
        # nodes): their grids' voxels make Cycles' volume bounds.
        self.attrs = set()

    def add(self, table, attr, factor, what, kind):
        if attr is None and kind == "emission":
            if any(abs(x) > 0 for x in factor):
                self.bounds_rad = [b + f for b, f in zip(self.bounds_rad, factor)]
                self.bounds_what.append(what)
            return
        if attr is None:
            if any(abs(x) > 0 for x in factor):
                fix = "link an Attribute node 'flame' (times a constant) to it, or set it to 0" if kind == "emission" else "link an Attribute node 'density' (times a constant) to it, or set it to 0"
                verb = "glows over" if kind == "emission" else "fills"
                raise ExportError(f"{what}: a constant {kind} ({[num(x) for x in factor]}) {verb} Cycles' volume bounds (whole 8^3-voxel blocks around the smoke, the empty voxels in them too); zonal's medium exists only in its voxels: {fix}")
            return
        old = table.get(attr, [0.0] * 3)
        table[attr] = [o + f for o, f in zip(old, factor)]

    def shader(self, node, what):
        t = node.type
        here = f"{what}, {node.bl_idname} '{node.name}'"
        if t == "ADD_SHADER":
            for sock in list(node.inputs)[:2]:
                if sock.is_linked:
                    self.shader(sock.links[0].from_node, what)
            return
        if t == "PRINCIPLED_VOLUME":
            return self.principled(node, here)
        if t in ("VOLUME_ABSORPTION", "VOLUME_SCATTER"):
            c = [f32(x) for x in constant_colour(socket(node, "Color"), f"{here}: Color")]
            attr, d = scalar(socket(node, "Density"), self.grids, f"{here}: Density")
            self.attrs.update([attr] if attr else [])
            d = max(d, 0.0)
            if t == "VOLUME_ABSORPTION":
                self.add(self.ka, attr, [max(1.0 - x, 0.0) * d for x in c], f"{here}: Density", "absorption")
            else:
                g = socket(node, "Anisotropy")
                g = constant_value(g, f"{here}: Anisotropy") if g is not None else 0.0
                if g:
                    warn(f"{here}: Anisotropy {f32(g)} is exported as isotropic scattering (zonal scatters isotropically)")
                phase = getattr(node, "phase", "HENYEY_GREENSTEIN")
                if phase != "HENYEY_GREENSTEIN":
                    warn(f"{here}: phase function {phase} is exported as isotropic scattering")
                self.add(self.ks, attr, [max(x, 0.0) * d for x in c], f"{here}: Density", "scattering")
            return
        if t == "EMISSION":
            c = [f32(x) for x in constant_colour(socket(node, "Color"), f"{here}: Color")]
            attr, k = scalar(socket(node, "Strength"), self.grids, f"{here}: Strength")
            self.attrs.update([attr] if attr else [])
            self.add(self.rad, attr, [k * x for x in c], f"{here}: Strength", "emission")
            return
        raise ExportError(f"{here}: zonal exports a volume made of Principled Volume, Volume Absorption, Volume Scatter and Emission nodes joined by Add Shader; replace this node")

    def principled(self, vol, what):
        attr_name = lambda n: (socket(vol, n).default_value if socket(vol, n) is not None else getattr(vol, n.lower().replace(" ", "_"), "")) or ""
        rho = f32(constant_value(socket(vol, "Density"), f"{what}: Density"))
        dattr = attr_name("Density Attribute")
        c = [f32(x) for x in constant_colour(socket(vol, "Color"), f"{what}: Color")]
        a = [f32(x) for x in constant_colour(socket(vol, "Absorption Color"), f"{what}: Absorption Color")]
        if dattr and self.grids.grid(dattr) is None:
            raise ExportError(f"{what}: Density Attribute '{dattr}' is not a grid zonal can map: set it to 'density' (or 'flame')")
        # Cycles clamps the colour to [0, 1] nowhere but the absorption's max(1 - c, 0).
        ks = [max(rho, 0.0) * max(x, 0.0) for x in c]
        ka = [max(rho, 0.0) * max(1.0 - x, 0.0) * max(1.0 - math.sqrt(max(y, 0.0)), 0.0) for x, y in zip(c, a)]
        self.add(self.ks, dattr or None, ks, f"{what}: Density (Density Attribute empty)", "scattering")
        self.add(self.ka, dattr or None, ka, f"{what}: Density (Density Attribute empty)", "absorption")
        g = constant_value(socket(vol, "Anisotropy"), f"{what}: Anisotropy")
        if g:
            warn(f"{what}: Anisotropy {f32(g)} is exported as isotropic scattering (zonal scatters isotropically)")
        cattr = attr_name("Color Attribute")
        if cattr:
            warn(f"{what}: Color Attribute '{cattr}' is not exported: zonal's albedo comes from the constant Color {c} alone")
        # Emission: Strength x Color, radiance per unit length, not times density.
        ec = [f32(x) for x in constant_colour(socket(vol, "Emission Color", "Emission"), f"{what}: Emission Color")]
        eattr, es = scalar(socket(vol, "Emission Strength"), self.grids, f"{what}: Emission Strength")
        self.attrs.update([eattr] if eattr else [])
        # PrincipledVolumeNode::attributes: the density and colour attributes when Density is
        # above 0 (or linked), the temperature attribute when Blackbody Intensity is.
        if rho > 0:
            self.attrs.update(x for x in (dattr, cattr) if x)
        tsock = socket(vol, "Blackbody Intensity")
        if tsock is not None and (tsock.is_linked or tsock.default_value > 0):
            tattr = attr_name("Temperature Attribute")
            self.attrs.update([tattr] if tattr else [])
        if es > 0:
            self.add(self.rad, eattr, [es * x for x in ec], f"{what}: Emission Strength", "emission")
        b = constant_value(socket(vol, "Blackbody Intensity"), f"{what}: Blackbody Intensity")
        if b > 0:
            T = f32(constant_value(socket(vol, "Temperature"), f"{what}: Temperature"))
            tint = [f32(x) for x in constant_colour(socket(vol, "Blackbody Tint"), f"{what}: Blackbody Tint")]
            tattr = attr_name("Temperature Attribute")
            ds = self.grids.ds
            if tattr == "temperature" and self.grids.grid("flame"):
                ign, tmax = f32(ds.flame_ignition), f32(ds.flame_max_temp)
                temp = {"grid": self.grids.grid("flame"), "offset": num(T * ign), "scale": num(T * (tmax - ign)), "above": 0.01}
            elif tattr and self.grids.grid(tattr):
                temp = {"grid": self.grids.grid(tattr), "offset": 0.0, "scale": num(T), "above": 0.0}
            elif tattr == "temperature":
                raise ExportError(f"{what}: Blackbody Intensity {b} with Temperature Attribute 'temperature', but the cache has no flame grid (Blender makes 'temperature' from flame): the domain makes no fire, so Cycles' blackbody fills its volume bounds at {T} K; set Blackbody Intensity to 0, or give the flow Fire and bake again")
            elif not tattr:
                # No temperature attribute: Cycles' T is T0 everywhere in its volume bounds.
                self.bounds_bb = {"temperature": num(T), "intensity": num(b), "tint": [num(x) for x in tint]}
                self.bounds_what.append(f"{what}: Blackbody Intensity {b} (Temperature Attribute empty)")
                return
            else:
                raise ExportError(f"{what}: Blackbody Intensity {b} with Temperature Attribute '{tattr}', which is not a grid zonal can map: set Temperature Attribute to 'temperature' (or 'flame'), empty it (Cycles' volume bounds glow at {T} K then), or set Blackbody Intensity to 0")
            self.blackbody = {"temperature": temp, "intensity": num(b), "tint": [num(x) for x in tint]}

    def medium_fields(self, what):
        ext = {}
        for table in (self.ka, self.ks):
            for attr, f in table.items():
                if any(x > 0 for x in f):
                    ext.setdefault(attr, [0.0] * 3)
                    ext[attr] = [e + x for e, x in zip(ext[attr], f)]
        if len(ext) > 1:
            raise ExportError(f"{what}: its extinction comes from several grids ({sorted(ext)}); zonal's Kt is one grid times a constant per band: drive every Density by the same Attribute")
        if not ext:
            raise ExportError(f"{what}: it neither absorbs nor scatters, and zonal's zones need an extinction (Kt > 0) where the medium is: add a Volume Absorption whose Density is Attribute 'density' (times a constant), or a Principled Volume")
        attr, kt = next(iter(ext.items()))
        ks = self.ks.get(attr, [0.0] * 3)
        fields = {"kt": {"grid": self.grids.grid(attr), "scale": [num(x) for x in kt]},
                  "albedo": [num(s / t) if t > 0 else 0.0 for s, t in zip(ks, kt)]}
        rad = {k: v for k, v in self.rad.items() if any(x != 0 for x in v)}
        if len(rad) > 1:
            raise ExportError(f"{what}: its emission comes from several grids ({sorted(rad)}); zonal's radiance is one grid times a constant per band: drive every emission strength by the same Attribute")
        if rad:
            attr, k = next(iter(rad.items()))
            fields["radiance"] = {"grid": self.grids.grid(attr), "scale": [num(x) for x in k]}
        if self.blackbody:
            fields["blackbody"] = self.blackbody
        if any(x > 0 for x in self.bounds_rad) or self.bounds_bb:
            fields["cycles_bounds"] = self.cycles_bounds(what)
        return fields

    def cycles_bounds(self, what):
        """Cycles' volume bounds of the domain (intern/cycles/scene/volume.cpp, VolumeMeshBuilder):
        the voxels of every grid the shader reads whose value is above the domain's Empty Space
        (clipping), dilated by the interpolation's padding, meshed as whole 8^3-voxel blocks."""
        ds, shown = self.grids.ds, "; ".join(self.bounds_what)
        sc = bpy.context.scene
        if sc.render.use_motion_blur or any(getattr(vl, "use_pass_vector", False) for vl in sc.view_layers):
            raise ExportError(f"{what}: {shown}: a constant emission glows over Cycles' volume bounds, and with motion blur (or a Vector pass) Cycles adds the velocity grid to them, padded by the motion, which zonal cannot read: turn Motion Blur (and the Vector pass) off")
        clip = float(ds.clipping)
        seeds = {}
        for a in sorted(self.attrs):
            if a in ("density", "flame"):
                g = self.grids.grid(a)
                if g is not None:  # no such grid: Cycles has no voxels of it either
                    seeds[g] = min(seeds.get(g, math.inf), clip)
            elif a == "temperature":
                # Blender's temperature: ignition + flame (max - ignition) where flame > 0.01, else 0.
                g = self.grids.grid("flame")
                ign, tmax = float(ds.flame_ignition), float(ds.flame_max_temp)
                if g is not None:
                    if not (ign > clip and tmax >= ign):
                        raise ExportError(f"{what}: {shown}: a constant emission glows over Cycles' volume bounds, which the 'temperature' attribute seeds where it is above the Empty Space {clip:g}; with flame ignition {ign:g} and maximum temperature {tmax:g} that is not 'flame > 0.01': set the ignition above the Empty Space and the maximum temperature at least the ignition")
                    seeds[g] = min(seeds.get(g, math.inf), 0.01)
            elif a in ("color", "heat", "velocity"):
                raise ExportError(f"{what}: {shown}: a constant emission glows over Cycles' volume bounds, and the shader reads the '{a}' attribute, whose grid is part of them but not one zonal reads: clear it (e.g. the Principled Volume's Color Attribute), or set the emission to 0")
        if not seeds:
            raise ExportError(f"{what}: {shown}: a constant emission glows over Cycles' volume bounds, but the shader reads no grid of the domain, so Cycles builds no bounds and renders nothing there: read Attribute 'density' (the Principled Volume's Density above 0), or set the emission to 0")
        interp = getattr(self.owner_material.cycles, "volume_interpolation", "LINEAR") if self.owner_material else "LINEAR"
        padding = {"CLOSEST": 0, "LINEAR": 1, "CUBIC": 2}.get(interp, 1)
        if self.vacuum_below <= 0:
            raise ExportError(f"{what}: {shown}: a constant emission glows over Cycles' volume bounds, whose empty voxels zonal keeps at --vacuum-below so that they emit; it is {self.vacuum_below}: give --vacuum-below above 0 (default 1e-4)")
        out = {"grids": [{"grid": g, "above": seeds[g]} for g in sorted(seeds)], "padding": padding}
        if any(x > 0 for x in self.bounds_rad):
            out["radiance"] = [num(x) for x in self.bounds_rad]
        if self.bounds_bb:
            out["blackbody"] = self.bounds_bb
        return out


def volume_material(obj, grids, vacuum_below):
    """The medium's kt, albedo, radiance and blackbody fields from the domain's volume shader."""
    mat = obj.active_material
    if mat is None:
        raise ExportError(f"fluid domain '{obj.name}' has no material: Cycles renders it empty; add a Principled Volume material (quick_smoke makes one) or remove the domain")
    nt, out = output_node(mat)
    vol = linked_from(out.inputs.get("Volume")) if out is not None else None
    what = f"fluid domain '{obj.name}', material '{mat.name}'"
    if vol is None:
        raise ExportError(f"{what}: nothing is linked to its Volume output: Cycles renders it empty; link a Principled Volume (quick_smoke makes one) or remove the domain")
    v = Volume(obj.name, grids)
    v.owner_material, v.vacuum_below = mat, vacuum_below
    v.shader(vol, what)
    return v.medium_fields(what)


# ---------------------------------------------------------------- writers

def write_atomic(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def safe_name(name):
    s = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)
    return s or "object"


class Export:
    def __init__(self, args):
        self.args = args
        self.out = os.path.abspath(args.out)
        self.dir = os.path.dirname(self.out)
        self.scene = bpy.context.scene
        self.materials = {}
        self.surfaces = []
        self.media = []
        self.left_out = []
        self.files = {}  # relative name -> text (OBJ, camera path) or ("copy", source path)
        self.voxel_sizes = []

    def unique(self, stem, ext):
        """A file name not yet used ('Cube.001' and 'Cube 001' both make 'Cube_001')."""
        n, k = stem + ext, 1
        while n in self.files or n == os.path.basename(self.out):
            n, k = f"{stem}-{k}{ext}", k + 1
        return n

    def leave_out(self, obj, why):
        line = f"object '{obj.name}' ({obj.type}): {why}"
        self.left_out.append(line)
        warn("left out: " + line)

    def material_name(self, refl, emis, hint):
        key = (tuple(num(x) for x in refl), tuple(num(x) for x in emis))
        for n, m in self.materials.items():
            if m["_key"] == key:
                return n
        n = safe_name(hint)
        while n in self.materials:
            n += "_"
        self.materials[n] = {"_key": key, "reflectance": [num(x) for x in refl], "emission": [num(x) for x in emis]}
        return n

    # -- meshes
    def mesh(self, obj, dg):
        ev = obj.evaluated_get(dg)
        me = ev.to_mesh()
        try:
            me.calc_loop_triangles()
            m = ev.matrix_world
            verts = [to_y_up(m @ v.co) for v in me.vertices]
            by_slot = {}
            # A four-cornered face that is a parallelogram (a plane, a cube, a wall) is written as a
            # quad: zonal meshes it as a grid of quad patches (a 2 x 2 m plane at 0.1 m: 400 a side,
            # not 1,682). Every other face as Blender's own loop triangles.
            from mathutils import Vector
            quads = set()
            for poly in me.polygons:
                if poly.loop_total == 4:
                    a, b, c, d = (Vector(verts[v]) for v in poly.vertices)
                    longest = max((b - a).length, (c - b).length, (d - c).length, (a - d).length)
                    if longest > 0 and (a + c - b - d).length <= 1e-6 * longest and ((b - a).cross(d - a)).length > 1e-12 * longest * longest:
                        quads.add(poly.index)
                        by_slot.setdefault(poly.material_index, []).append(tuple(poly.vertices))
            for t in me.loop_triangles:
                if t.polygon_index not in quads:
                    by_slot.setdefault(t.material_index, []).append(tuple(t.vertices))
            if not by_slot:
                self.leave_out(obj, "its evaluated mesh has no faces")
                return
            for slot, tris in sorted(by_slot.items()):
                mat = obj.material_slots[slot].material if slot < len(obj.material_slots) else None
                refl, emis = surface_material(mat, obj.name)
                what = f"object '{obj.name}', material '{mat.name if mat else '(none)'}'"
                check_reflectance(refl, what)
                used = sorted({i for tri in tris for i in tri})
                index = {v: k + 1 for k, v in enumerate(used)}
                lines = [f"# {obj.name}, material slot {slot}: exported by {PROG} (y-up, world transform applied)"]
                lines += ["v %.9g %.9g %.9g" % tuple(verts[v]) for v in used]
                lines += ["f " + " ".join(str(index[v]) for v in face) for face in tris]
                fname = self.unique(f"{safe_name(obj.name)}-{slot}", ".obj")
                self.files[fname] = "\n".join(lines) + "\n"
                mname = self.material_name(refl, emis, mat.name if mat else "default")
                self.surfaces.append({"type": "obj", "name": f"{obj.name}:{slot}", "file": fname, "material": mname, "sides": "two"})
        finally:
            ev.to_mesh_clear()

    # -- lights
    def light(self, obj):
        L = obj.data
        if L.type != "AREA":
            self.leave_out(obj, f"a {L.type.lower()} light: zonal has only emitting surfaces; use an area light")
            return
        if L.shape not in ("SQUARE", "RECTANGLE"):
            raise ExportError(f"area light '{obj.name}' has shape {L.shape}: only SQUARE and RECTANGLE area lights can be exported (zonal quads); change its shape")
        sx = L.size
        sy = L.size if L.shape == "SQUARE" else L.size_y
        m = obj.matrix_world
        centre = m.translation
        ex = m.to_3x3().col[0] * sx
        ey = m.to_3x3().col[1] * sy
        ex_w, ey_w = to_y_up(ex), to_y_up(ey)
        # Front normal edge_u x edge_v must be the light's local -Z: edge_u = y edge, edge_v = x edge.
        origin = to_y_up(centre - 0.5 * ex - 0.5 * ey)
        area = ex.cross(ey).length
        if area <= 0:
            raise ExportError(f"area light '{obj.name}' has zero area (size {sx} x {sy}, scale {tuple(obj.scale)}): give it a size")
        spread = getattr(L, "spread", math.pi)
        if spread < math.pi - 1e-6:
            warn(f"area light '{obj.name}': spread {math.degrees(spread):.1f} deg is exported as a Lambertian emitter (180 deg)")
        emis = [L.energy * c / area for c in L.color]
        mname = self.material_name([0.0] * 3, emis, f"light-{obj.name}")
        self.surfaces.append({"type": "quad", "name": obj.name, "origin": vec(origin), "edge_u": vec(ey_w), "edge_v": vec(ex_w), "material": mname})

    # -- fluid domains
    def domain(self, obj, mod, frame):
        ds = mod.domain_settings
        name = obj.name
        if ds.domain_type != "GAS":
            raise ExportError(f"fluid domain '{name}' is a {ds.domain_type} domain: only gas (smoke and fire) domains are media; remove it or hide it from render")
        if ds.cache_data_format != "OPENVDB":
            raise ExportError(f"fluid domain '{name}' caches in {ds.cache_data_format}: set Cache > Format Volumes to OpenVDB and bake again")
        if ds.use_adaptive_domain:
            raise ExportError(f"fluid domain '{name}' uses an adaptive domain (its grid moves every frame): turn Adaptive Domain off and bake again")
        # Zones are axis-aligned: the domain's axes must map to world axes (checked before the cache).
        r3 = obj.matrix_world.to_3x3()
        for i in range(3):
            d = [snap(x, 1e-6) for x in to_y_up(r3.col[i].normalized())]
            if sum(1 for x in d if x != 0.0) != 1:
                e = [round(math.degrees(x), 4) for x in obj.matrix_world.to_euler()]
                raise ExportError(f"fluid domain '{name}' is rotated (Euler XYZ {e} deg) so that its local {'xyz'[i]} axis is not along a world axis: zonal zones are axis-aligned boxes, so only rotations by multiples of 90 degrees can be exported; rotate it by a multiple of 90 degrees and bake again")
        cdir = bpy.path.abspath(ds.cache_directory)
        # With Noise, Cycles renders the upres grids of the noise cache (density_noise, flame_noise).
        noise = bool(ds.use_noise)
        sub, stem, dens = ("noise", "fluid_noise", "density_noise") if noise else ("data", "fluid_data", "density")
        vdb = os.path.join(cdir, sub, "%s_%04d.vdb" % (stem, frame))
        if not os.path.isfile(vdb):
            bake = "Bake Data, then Bake Noise (or Bake All)" if noise else "Bake Data"
            raise ExportError(f"fluid domain '{name}': no baked {'noise ' if noise else ''}cache for frame {frame} ({vdb}): bake the domain ({bake}) over frames {ds.cache_frame_start}-{ds.cache_frame_end} or pick a baked --frame")
        h, t, grids = vdb_transform(vdb, name, dens)
        if dens not in grids:
            raise ExportError(f"fluid domain '{name}': {vdb} has no {dens} grid (grids: {sorted(grids)})")
        # Blender's domain: the mesh's object-space box, cut into res cells per axis.
        vs = [v.co for v in obj.data.vertices]
        if not vs:
            raise ExportError(f"fluid domain '{name}' has no vertices")
        lo = [min(v[i] for v in vs) for i in range(3)]
        hi = [max(v[i] for v in vs) for i in range(3)]
        m = obj.matrix_world
        r3 = m.to_3x3()
        world_size = [(r3.col[i] * (hi[i] - lo[i])).length for i in range(3)]
        res = [round(s / h) for s in world_size]
        for i in range(3):
            if res[i] < 1 or abs(world_size[i] / h - res[i]) > 1e-3:
                raise ExportError(f"fluid domain '{name}': its {'xyz'[i]} size {world_size[i]:.6g} m is not a whole number of the cache's {h:.6g} m voxels, so Blender's cells are not cubes: make the domain's dimensions multiples of one cell (size / resolution) and bake again")
        want = ds.resolution_max * (ds.noise_scale if noise else 1)
        if max(res) != want:
            raise ExportError(f"fluid domain '{name}': {vdb} has {h:.6g} m voxels, {res} over the domain, but the domain's {'resolution x noise scale' if noise else 'resolution'} is {want}: the cache is from other settings; bake again")
        cell_local = [(hi[i] - lo[i]) / res[i] for i in range(3)]
        # Cache voxel centre x (its own space) = i h + t <-> Blender cell i centre, lo + (i + 1/2) cell.
        from mathutils import Vector
        corner = Vector([lo[i] + cell_local[i] * (0.5 - t[i] / h) for i in range(3)])
        axes = []
        for i in range(3):
            a = to_y_up(r3.col[i] * (cell_local[i] / h))
            a = [snap(x, 1e-6) for x in a]
            nz = [c for c in range(3) if a[c] != 0.0]
            if len(nz) != 1 or abs(abs(a[nz[0]]) - 1.0) > 0:
                raise ExportError(f"fluid domain '{name}': one cell along its local {'xyz'[i]} axis is {a} in the world, not one cache voxel ({h:.6g} m) along a world axis (a sheared or non-cubic domain): make its dimensions multiples of one cell and bake again")
            axes.append(a)
        origin = to_y_up(m @ corner)
        base = self.unique(f"{safe_name(name)}-{stem}_{frame:04d}", ".vdb")
        self.files[base] = ("copy", vdb)
        fields = volume_material(obj, Grids(grids, noise, ds), self.args.vacuum_below)
        if "cycles_bounds" in fields and any(abs(x) > 1e-9 * h for x in t):
            raise ExportError(f"fluid domain '{name}': {vdb} has its grid transform translated by {t}; Cycles' volume bounds are whole 8^3-voxel blocks from the domain's corner cell, which zonal places at voxel index 0: bake again (Mantaflow's own caches start at 0)")
        medium = {"type": "vdb", "name": name, "file": base,
                  "placement": {"origin": vec(origin), "x_axis": axes[0], "y_axis": axes[1], "z_axis": axes[2]}}
        medium.update(fields)
        medium["vacuum_below"] = self.args.vacuum_below
        # Cycles samples a fluid domain's grids trilinearly (the material's Volume > Interpolation).
        medium["interpolation"] = "trilinear"
        mat = obj.active_material
        if mat is not None and getattr(mat.cycles, "volume_interpolation", "LINEAR") == "CUBIC":
            warn(f"fluid domain '{name}': its material's volume interpolation is Cubic; zonal reads the grids trilinearly (Linear)")
        self.media.append(medium)
        # Zones at the simulation's own cells: a Noise cache's upres detail is drawn by the render and
        # the bake at its voxels, the multiply scattered light it barely changes is solved on the base grid.
        self.voxel_sizes.append(h * (ds.noise_scale if noise else 1))
        extra = "".join(f", {k} = {json.dumps(fields[k])}" for k in ("radiance", "blackbody", "cycles_bounds") if k in fields)
        info(f"fluid domain '{name}': {vdb}, voxel {h:g} m, {res[0]}x{res[1]}x{res[2]} cells{' (Noise upres)' if noise else ''}, Kt = {fields['kt']['scale']} x {fields['kt']['grid']}{extra}")

    # -- camera
    def camera_path(self, cam):
        sc = self.scene
        r = sc.render
        pct = self.args.resolution_percent if self.args.resolution_percent is not None else r.resolution_percentage
        w = max(1, int(r.resolution_x * pct / 100.0))
        hgt = max(1, int(r.resolution_y * pct / 100.0))
        if abs(r.pixel_aspect_x - r.pixel_aspect_y) > 1e-9:
            raise ExportError(f"scene '{sc.name}': pixel aspect {r.pixel_aspect_x}:{r.pixel_aspect_y} is not square; zonal images have square pixels: set Pixel Aspect X and Y equal")
        cd = cam.data
        if cd.type != "PERSP":
            raise ExportError(f"camera '{cam.name}' is {cd.type}: only perspective cameras can be exported")
        frames = []
        for f in range(sc.frame_start, sc.frame_end + 1):
            sc.frame_set(f)
            dg = bpy.context.evaluated_depsgraph_get()
            ce = cam.evaluated_get(dg)
            if abs(ce.data.shift_x) > 1e-9 or abs(ce.data.shift_y) > 1e-9:
                raise ExportError(f"camera '{cam.name}' at frame {f}: lens shift ({ce.data.shift_x}, {ce.data.shift_y}) is an off-axis projection zonal cannot express: set Shift X and Y to 0")
            vfov = sensor_fit_vfov(ce.data, r)
            # Blender's own projection (float32) must agree: p[1][1] = 1 / tan(vfov / 2).
            p = ce.calc_matrix_camera(dg, x=r.resolution_x, y=r.resolution_y, scale_x=r.pixel_aspect_x, scale_y=r.pixel_aspect_y)
            vb = 2.0 * math.degrees(math.atan(1.0 / p[1][1]))
            if abs(vb - vfov) > 1e-4:
                raise ExportError(f"camera '{cam.name}' at frame {f}: the sensor-fit rule gives a vertical fov of {vfov} deg but Blender's projection {vb} deg: a camera setting this exporter does not know")
            aspect = p[1][1] / p[0][0]
            if abs(aspect - w / hgt) > 1e-3 * aspect:
                warn(f"camera '{cam.name}': {w}x{hgt} pixels have aspect {w / hgt:.5f}, Blender's frame {aspect:.5f} (rounded resolution)")
            mw = ce.matrix_world.normalized()
            rot = mw.to_3x3()
            eye = mw.translation
            fwd = -rot.col[2]
            up = rot.col[1]
            frames.append({"name": f"{cam.name}-{f:04d}", "eye": vec(to_y_up(eye)), "look_at": vec(to_y_up(eye + fwd)),
                           "up": vec(to_y_up(up)), "vfov_deg": vfov, "width": w, "height": hgt})
        return frames

    def world(self, sc):
        """A world that lights the scene is left out, loudly: zonal has no environment light."""
        w = sc.world
        if w is None:
            return
        colour, strength = list(w.color), 1.0
        nt = getattr(w, "node_tree", None)
        # As for materials: Blender 5 always uses nodes (use_nodes is deprecated there).
        if nt is not None and (bpy.app.version >= (5, 0, 0) or w.use_nodes):
            out = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputWorld" and n.is_active_output), None)
            sock = out.inputs["Surface"] if out else None
            if sock is None or not sock.is_linked:
                return
            bg = sock.links[0].from_node
            if bg.bl_idname != "ShaderNodeBackground" or any(i.is_linked for i in bg.inputs):
                self.leave_out_world(f"its world '{w.name}' is a {bg.bl_idname} node tree")
                return
            colour, strength = list(bg.inputs["Color"].default_value)[:3], bg.inputs["Strength"].default_value
        lit = [round(c * strength, 6) for c in colour]
        if any(c > 0 for c in lit):
            self.leave_out_world(f"its world '{w.name}' (radiance {lit})")

    def leave_out_world(self, what):
        why = f"{what} lights the scene in Cycles, and zonal has no environment light: left out (set the world's colour to black, or its strength to 0, to compare zonal with Cycles)"
        warn(f"scene: {why}")
        self.left_out.append(f"the world: {why}")

    def run(self):
        a = self.args
        sc = self.scene
        frame = a.frame if a.frame is not None else sc.frame_current
        frame_range = (sc.frame_start, sc.frame_end)
        cam = sc.camera
        if cam is None:
            raise ExportError(f"scene '{sc.name}' has no active camera: set Scene > Camera")
        frames = self.camera_path(cam)
        sc.frame_set(frame)
        dg = bpy.context.evaluated_depsgraph_get()
        for obj in sorted(sc.objects, key=lambda o: o.name):
            if obj.hide_render:
                self.leave_out(obj, "hidden from render (Disable in Renders)")
                continue
            if obj.type == "CAMERA":
                if obj != cam:
                    self.leave_out(obj, "not the active camera")
                continue
            if obj.type == "LIGHT":
                self.light(obj)
                continue
            if obj.type == "EMPTY":
                if obj.instance_type != "NONE":
                    self.leave_out(obj, f"instances ({obj.instance_type}) are not exported; make them real")
                else:
                    self.leave_out(obj, "an empty renders nothing")
                continue
            fluid = [md for md in obj.modifiers if md.type == "FLUID"]
            if obj.type == "MESH" and fluid and fluid[0].fluid_type == "DOMAIN":
                self.domain(obj, fluid[0], frame)
                continue
            if obj.type == "MESH":
                self.mesh(obj, dg)
                continue
            self.leave_out(obj, "zonal has no counterpart for this object type; convert it to a mesh")
        self.world(sc)
        if not self.surfaces and not self.media:
            raise ExportError(f"scene '{sc.name}' has nothing zonal can export (no meshes, area lights or fluid domains)")
        zone = a.zone_size if a.zone_size is not None else (min(self.voxel_sizes) if self.voxel_sizes else 0.1)
        disc = {"patch_size": a.patch_size, "zone_size": num(zone)}
        if a.rays_per_element is not None:
            disc["formfactors"] = {"rays_per_element": a.rays_per_element}
        desc = f"Exported by tools/blender/zonal_export.py from {bpy.data.filepath or '(unsaved)'} (Blender {bpy.app.version_string}), frame {frame}; camera path '{cam.name}' = frames {frame_range[0]}-{frame_range[1]}."
        if self.left_out:
            desc += " Left out: " + "; ".join(self.left_out) + "."
        else:
            desc += " Nothing left out."
        mats = {n: {k: v for k, v in m.items() if k != "_key"} for n, m in self.materials.items()}
        path_name = safe_name(cam.name)
        path_file = self.unique(path_name, ".json")
        scene = {"description": desc, "bands": [{"name": b} for b in BANDS], "materials": mats,
                 "surfaces": self.surfaces, "media": self.media, "discretisation": disc,
                 "camera_paths": [{"name": path_name, "file": path_file}]}
        self.files[path_file] = json.dumps({"name": path_name, "frames": frames}, indent=1) + "\n"
        # Everything is checked: write the files, the scene last.
        os.makedirs(self.dir, exist_ok=True)
        for rel, content in self.files.items():
            p = os.path.join(self.dir, rel)
            if isinstance(content, tuple):
                shutil.copyfile(content[1], p + ".tmp")
                os.replace(p + ".tmp", p)
            else:
                write_atomic(p, content)
        write_atomic(self.out, json.dumps(scene, indent=1) + "\n")
        info(f"wrote {self.out}: {len(self.surfaces)} surfaces, {len(self.media)} media, {len(frames)} camera frames, {len(self.left_out)} objects left out")


def sensor_fit_vfov(cd, r):
    """Vertical field of view (full angle, degrees) by Blender's sensor-fit rule, in double.

    AUTO: the sensor width spans the longer image side; HORIZONTAL: the sensor width spans the
    width; VERTICAL: the sensor height spans the height (camera.data.angle_y is this only for
    VERTICAL). The image aspect counts the pixel aspect.
    """
    xasp = r.resolution_x * r.pixel_aspect_x
    yasp = r.resolution_y * r.pixel_aspect_y
    fit = cd.sensor_fit
    if fit == "AUTO":
        fit, sensor = ("HORIZONTAL" if xasp >= yasp else "VERTICAL"), cd.sensor_width
    else:
        sensor = cd.sensor_width if fit == "HORIZONTAL" else cd.sensor_height
    t = 0.5 * sensor / cd.lens  # tan of the half angle across the fitted side
    if fit == "HORIZONTAL":
        t *= yasp / xasp
    return 2.0 * math.degrees(math.atan(t))


def vdb_transform(path, owner, main="density"):
    """(voxel size h, translation t, grid names) of a cache file, read by Blender itself (the
    transform of grid `main`, else the first)."""
    vol = bpy.data.volumes.new(f"{PROG}-probe")
    try:
        vol.filepath = path
        vol.grids.load()
        if not vol.grids.is_loaded or len(vol.grids) == 0:
            raise ExportError(f"fluid domain '{owner}': Blender cannot read {path}: {vol.grids.error_message or 'no grids'}")
        g = vol.grids.get(main) or vol.grids[0]
        g.load()
        mo = [list(r) for r in g.matrix_object]
        names = {x.name for x in vol.grids}
    finally:
        bpy.data.volumes.remove(vol)
    d = [mo[0][0], mo[1][1], mo[2][2]]
    off = [mo[0][1], mo[0][2], mo[1][0], mo[1][2], mo[2][0], mo[2][1]]
    if any(abs(x) > 1e-12 for x in off) or not all(x > 0 for x in d) or max(d) - min(d) > 1e-9 * max(d):
        raise ExportError(f"fluid domain '{owner}': {path} has grid transform {mo}, not a uniform scale: not a Blender fluid cache zonal knows")
    return d[0], [mo[0][3], mo[1][3], mo[2][3]], names


def main():
    try:
        args = parse_args()
        if args.blend is not None:
            if not os.path.isfile(args.blend):
                raise ExportError(f"--blend {args.blend}: no such file")
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.blend))
        Export(args).run()
    except ExportError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr, flush=True)
        sys.exit(2)


# ---------------------------------------------------------------- add-on

try:
    from bpy_extras.io_utils import ExportHelper
    from bpy.props import FloatProperty, IntProperty, StringProperty
except ImportError:  # pragma: no cover (bpy without its UI modules)
    ExportHelper = object


class ZONAL_OT_export(bpy.types.Operator, ExportHelper):
    """Export the scene as a zonal scene: the same export as the command line's"""

    bl_idname = "export_scene.zonal"
    bl_label = "Export zonal scene"
    bl_options = {"PRESET"}
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
    patch_size: FloatProperty(name="Patch size", description="discretisation.patch_size (m)", default=0.1, min=1e-6, unit="LENGTH")
    zone_size: FloatProperty(name="Zone size", description="discretisation.zone_size (m); 0: the finest domain's simulation cell", default=0.0, min=0.0, unit="LENGTH")
    rays_per_element: IntProperty(name="Rays per element", description="discretisation.formfactors.rays_per_element; 0: zonal's default", default=0, min=0)
    vacuum_below: FloatProperty(name="Vacuum below", description="density below this is vacuum", default=1e-4, min=1e-12)

    def execute(self, context):
        a = argparse.Namespace(out=self.filepath, blend=None, frame=None, patch_size=self.patch_size, zone_size=self.zone_size or None,
                               rays_per_element=self.rays_per_element or None, resolution_percent=None, vacuum_below=self.vacuum_below)
        try:
            Export(checked(a)).run()
        except ExportError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"zonal scene written to {self.filepath}")
        return {"FINISHED"}


def menu_export(self, context):
    self.layout.operator(ZONAL_OT_export.bl_idname, text="zonal scene (.json)")


def register():
    bpy.utils.register_class(ZONAL_OT_export)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    bpy.utils.unregister_class(ZONAL_OT_export)


if __name__ == "__main__":
    main()
