"""Fits the probe images of docs/notes/2026-12-25-bounds-probe.py to the blocks of bounds.json
(tools/blender/tests/cycles_bounds.py --attributes density --frame 20 --out DIR/bounds.json), drawn
with a box filter (8 x 8 subpixels) and shifted by a trial offset; prints the mean |difference|.
Needs numpy and bpy (e.g. target/bpy-venv/bin/python):

    python docs/notes/2026-12-25-bounds-probe-fit.py DIR     (DIR holds probe-top.exr, probe-side.exr)

The smoke box's domain: 40^3 cells of 0.04 m from (-0.8, -0.8, 0.1).
"""
import bpy, json, sys, numpy as np
d = sys.argv[-1].rstrip("/") + "/"
blocks = set(tuple(b) for b in json.load(open(d + "bounds.json"))["blocks"])
cell = 1.6 / 40; N = 400; px = 2.0 / N; S = 8
def load(p):
    im = bpy.data.images.load(p); w, h = im.size
    return np.array(im.pixels[:], dtype=np.float64).reshape(h, w, 4)[::-1][..., 0]
B = np.zeros((12, 12, 12))
for b in blocks: B[b[0] + 2, b[1] + 2, b[2] + 2] = 1
colx = B.sum(axis=2) * 8 * cell   # top: (bx, by)
colz = B.sum(axis=1) * 8 * cell   # side: (bx, bz)
def pred(view, ox, oy):
    sub = (np.arange(N * S) + 0.5) / S * px
    u = -1 + sub + 0.8 - ox; v = 1 - sub
    bx = np.floor(u / (8 * cell)).astype(int) + 2
    if view == "top":
        bv = np.floor((v + 0.8 - oy) / (8 * cell)).astype(int) + 2; T = colx
    else:
        bv = np.floor((v + 0.9 - 0.1 - oy) / (8 * cell)).astype(int) + 2; T = colz
    ok = lambda a: np.clip(a, 0, 11)
    P = T[ok(bx)[None, :], ok(bv)[:, None]]
    P *= ((bx >= 0) & (bx < 12))[None, :] * ((bv >= 0) & (bv < 12))[:, None]
    return P.reshape(N, S, N, S).mean(axis=(1, 3))
for view in ("top", "side"):
    img = load(d + f"probe-{view}.exr")
    vol = len(blocks) * (8 * cell) ** 3
    print(view, f"volume in the image {img.sum() * px * px:.6g} m^3, of the blocks {vol:.6g} m^3, ratio {img.sum() * px * px / vol:.6f}")
    best = None
    for ox in np.arange(0.0, 0.0051, 0.0005):
        for oy in np.arange(0.0, 0.0051, 0.0005):
            e = np.abs(img - pred(view, ox, oy)).mean()
            if best is None or e < best[0]: best = (e, ox, oy)
    e0 = np.abs(img - pred(view, 0, 0)).mean()
    print(view, "mean|diff| at offset 0:", e0, "best", best, "noise scale (mean img)", img.mean())
