#!/usr/bin/env bash
# compare.sh VARIANT_DIR [FRAME]
# zonal against Cycles for one shot of tools/blender/shots/make_shot.py, laid out as
#   VARIANT_DIR/shot.blend, VARIANT_DIR/scene/scene.json (zonal_export.py --frame FRAME),
#   VARIANT_DIR/cycles-box-2048.exr (tools/blender/shots/cycles-reference SHOT.blend FRAME 2048 ...:
#   a true 1-pixel box filter; else cycles-2048.exr, with a warning).
# Runs the pipeline (make SCENE=... OUT=VARIANT_DIR/zonal) for a one-frame camera path holding the
# exported path's frame FRAME (default 20; path frame FRAME - frame_start), then zonal-compare of
# that image against the Cycles EXR (its alpha is ignored), and prints the block relMAE, pixel
# relMAE and the ratio of mean Rec.709 luminance zonal / Cycles (read with Blender). Run from the
# repository root; the tools are built by make. Writes VARIANT_DIR/zonal/ and compare.json there.
set -euo pipefail
[ $# -ge 1 ] || { sed -n 2,10p "$0"; exit 2; }
dir=$(cd "$1" && pwd); frame=${2:-20}
scene=$dir/scene/scene.json; ref=$dir/cycles-box-2048.exr; out=$dir/zonal
if [ ! -f "$ref" ] && [ -f "$dir/cycles-2048.exr" ]; then
    ref=$dir/cycles-2048.exr
    echo "compare.sh: warning: no cycles-box-2048.exr; comparing with $ref, which may not be box-filtered" >&2
fi
for f in "$scene" "$ref"; do [ -f "$f" ] || { echo "compare.sh: $f is missing" >&2; exit 2; }; done
mkdir -p "$out"
python3 - "$scene" "$frame" "$out/frame.json" <<'PY'
import json, os, sys
scene, frame, dest = sys.argv[1], int(sys.argv[2]), sys.argv[3]
s = json.load(open(scene))
path = json.load(open(os.path.join(os.path.dirname(scene), s["camera_paths"][0]["file"])))
want = f"{path['name']}-{frame:04d}"
fr = [f for f in path["frames"] if f["name"] == want]
if not fr:
    sys.exit(f"compare.sh: no camera frame {want} in the exported path")
json.dump({"name": "frame", "frames": fr}, open(dest, "w"), indent=1)
PY
s=$(date +%s.%N)
make SCENE="$scene" OUT="$out" CAMERAS="$out/frame.json" STAGE_FLAGS=--quiet
e=$(date +%s.%N)
img=$out/images/frame/0000.exr
target/release/zonal-compare "$img" "$ref" --json "$dir/compare.json" --error-image "$dir/error.png" --quiet
python3 - "$dir/compare.json" "$s" "$e" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
print(f"block relMAE {100 * c['block_rel_mae']:.2f} %, pixel relMAE {100 * c['pixel_rel_mae']:.2f} %, zonal pipeline {float(sys.argv[3]) - float(sys.argv[2]):.1f} s")
PY
blender -b --factory-startup --python-expr "
import bpy, sys
def lum(p):
    im = bpy.data.images.load(p); px = im.pixels[:]; n = len(px) // 4
    w = (0.2126, 0.7152, 0.0722)
    return sum(w[k] * sum(px[k::4]) for k in range(3)) / n
a, b = lum('$img'), lum('$ref')
print(f'mean luminance: zonal {a:.6g}, Cycles {b:.6g}, ratio zonal / Cycles {a / b:.4f}')
" 2>/dev/null | grep '^mean luminance'
