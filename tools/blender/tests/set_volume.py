"""Gives a test shot's fluid domain another volume material, for tests/blender.rs; saves a copy.

    blender -b shot.blend -P set_volume.py -- --volume KIND --out other.blend

KIND: hand (Emission, Strength = Attribute 'flame' x 20, colour (1, 0.5, 0.25), + Volume
Absorption, Density = Attribute 'density' x 5, + Volume Scatter, colour 0.5, Density = Attribute
'density' x 5, Anisotropy 0.3, joined by Add Shader), no-temperature (the Principled Volume's
Temperature Attribute emptied, Blackbody Intensity 1), heat-temperature (its Temperature Attribute
'heat'), emission (its Emission Strength 2, a
constant), emission-colour-attribute (that and the Principled Volume's Color Attribute 'color'),
texture (Volume Absorption whose Density is a Noise Texture), colour-attribute (the Principled
Volume's Color Attribute 'color'), constant-density (its Density Attribute emptied: a constant
density over Cycles' volume bounds). The cache stays (a material change keeps the bake).
"""
import argparse
import os
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
p = argparse.ArgumentParser()
p.add_argument("--volume", required=True, choices=["hand", "no-temperature", "heat-temperature", "emission", "emission-colour-attribute", "texture", "colour-attribute", "constant-density"])
p.add_argument("--out", required=True)
a = p.parse_args(argv)
mat = bpy.data.objects["Smoke Domain"].active_material
nt = mat.node_tree
vol = nt.nodes.get("Principled Volume")
out = next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL")


def attr_times(name, k):
    at = nt.nodes.new("ShaderNodeAttribute")
    at.attribute_name = name
    mul = nt.nodes.new("ShaderNodeMath")
    mul.operation = "MULTIPLY"
    nt.links.new(at.outputs["Fac"], mul.inputs[0])
    mul.inputs[1].default_value = k
    return mul.outputs[0]


def add(x, y):
    s = nt.nodes.new("ShaderNodeAddShader")
    nt.links.new(x, s.inputs[0])
    nt.links.new(y, s.inputs[1])
    return s.outputs[0]


if a.volume == "hand":
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (1.0, 0.5, 0.25, 1.0)
    nt.links.new(attr_times("flame", 20.0), em.inputs["Strength"])
    ab = nt.nodes.new("ShaderNodeVolumeAbsorption")
    ab.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    nt.links.new(attr_times("density", 5.0), ab.inputs["Density"])
    sc = nt.nodes.new("ShaderNodeVolumeScatter")
    sc.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1.0)
    sc.inputs["Anisotropy"].default_value = 0.3
    nt.links.new(attr_times("density", 5.0), sc.inputs["Density"])
    nt.links.new(add(add(em.outputs[0], ab.outputs[0]), sc.outputs[0]), out.inputs["Volume"])
elif a.volume == "no-temperature":
    vol.inputs["Blackbody Intensity"].default_value = 1.0
    vol.inputs["Temperature Attribute"].default_value = ""
elif a.volume == "heat-temperature":
    vol.inputs["Blackbody Intensity"].default_value = 1.0
    vol.inputs["Temperature Attribute"].default_value = "heat"
elif a.volume == "emission":
    vol.inputs["Emission Strength"].default_value = 2.0
elif a.volume == "emission-colour-attribute":
    vol.inputs["Emission Strength"].default_value = 2.0
    vol.inputs["Color Attribute"].default_value = "color"
elif a.volume == "texture":
    ab = nt.nodes.new("ShaderNodeVolumeAbsorption")
    tex = nt.nodes.new("ShaderNodeTexNoise")
    nt.links.new(tex.outputs["Fac"], ab.inputs["Density"])
    nt.links.new(ab.outputs[0], out.inputs["Volume"])
elif a.volume == "colour-attribute":
    vol.inputs["Color Attribute"].default_value = "color"
elif a.volume == "constant-density":
    vol.inputs["Density Attribute"].default_value = ""
bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(a.out), copy=True)
sys.stdout.flush()
os._exit(0)
