#!/usr/bin/env python3
# Per-surface reflected power of a zonal pipeline output against zonal-reference --radiosity.
# usage: 2026-12-25-surface-power.py OUT RAD.json [SCENE.json]   (OUT holds elements.zel and solution-<BAND>.zsol; needs numpy)
# A surface is split by the sign of its dominant normal axis (the two sides of a two-sided plane).
import json, sys, numpy as np
def art(f):
    raw = open(f, "rb").read(128)
    ml = int.from_bytes(raw[32:40], "little")
    meta = json.loads(open(f, "rb").read(128 + ml)[128:])
    secs = {}
    for s in meta["sections"]:
        dt = {"f64": "<f8", "f32": "<f4", "u32": "<u4", "u8": "u1"}[s["dtype"]]
        secs[s["name"]] = np.memmap(f, dtype=dt, mode="r", offset=s["offset"], shape=tuple(s["shape"]))
    return meta, secs
# usage: surfpow.py OUTDIR RAD.json [scene.json]
out, radf = sys.argv[1], sys.argv[2]
m, e = art(out + "/elements.zel")
P = m["info"]["patches"]
area = np.array(e["patch_area"]); surf = np.array(e["patch_surface"])
rad = json.load(open(radf))
bands = rad["bands"]
names = None
if len(sys.argv) > 3:
    names = [s["name"] for s in json.load(open(sys.argv[3]))["surfaces"]]
refB = np.zeros((P, len(bands))); refS = np.zeros((P, len(bands))); have = np.zeros(P, bool)
for el in rad["elements"]:
    if el["kind"] == "patch":
        i = el["index"]; refB[i] = el["radiosity"]; refS[i] = el["stderr"]; have[i] = True
normal = np.array(e["patch_normal"])
for bi, b in enumerate(bands):
    ms, sec = art(f"{out}/solution-{b}.zsol")
    B = np.array(sec["radiosity"])[:P]
    Hd = np.array(sec["incident_direct"])[:P]; H = np.array(sec["incident"])[:P]
    rho = np.array(e["patch_reflectance"])[:, bi]; E = np.array(e["patch_emission"])[:, bi]
    print(f"band {b}")
    for s in np.unique(surf):
        for side in (1, -1):
            # split two-sided surfaces by normal direction sign of the dominant axis
            sel0 = (surf == s) & have
            if not sel0.any(): continue
            ax = np.argmax(np.abs(normal[sel0]).sum(0))
            sel = sel0 & (np.sign(normal[:, ax]) == side)
            if not sel.any(): continue
            a = area[sel]
            pz = (a * B[sel]).sum(); pr = (a * refB[sel, bi]).sum()
            se = np.sqrt(((a * refS[sel, bi]) ** 2).sum())
            pd = (a * (E[sel] + rho[sel] * Hd[sel])).sum()
            nm = names[s] if names else str(s)
            if pr <= 0 and pz <= 0: continue
            print(f"  {nm:14s} ax{ax}{'+' if side>0 else '-'} n={sel.sum():5d} zonal={pz:10.4g} ref={pr:10.4g} ±{se:8.2g} ratio={pz/pr if pr>0 else float('nan'):.4f} direct/zonal={pd/pz if pz>0 else 0:.3f}")
