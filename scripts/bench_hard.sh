#!/usr/bin/env bash
# The hard objects' benchmark: `voxsphere run` (default config, --threads 2) over sets of real
# objects of ../shared/data that take the hard path (clusters, repaired lace-like labels), and one
# table per set: objects done and good (0 flips), D_A <= 0.1, the methods chosen, and the
# objects' pipeline seconds and microseconds per surface vertex (median, p90, max, sum).
#
# Sets (the default is repair97 and clustered37):
#   repair97     the sample of repair_shared_data_slow_test: every fourth non-genus-0 atlas label
#                of fewer than 30,000 voxels (files by name, labels in STATS.tsv order), less
#                five lace-like hippocampal sheets (97 objects)
#   clustered37  the 37 objects whose harmonic map has min area ratio < 1e-6
#                (benchmarks/sets/clustered37.csv, as clusters_shared_data_slow_test)
#   repair626    every non-genus-0 atlas label (the whole repaired set; hours)
#   glands16     16 synthetic gland-like convex blobs (ellipsoids of 20-36 mm with a shallow lobe),
#                sampled at 0.6 x 0.6 x 4, x 3, x 1.5 mm and at 1 mm, as MetaImage files written
#                into DIR/glands16/: convex shapes whose graph the pre-detection may misread
#
# Usage: scripts/bench_hard.sh [--bin VOXSPHERE] [--out DIR] [--threads N] [--set KEY=VALUE]...
#                              [SET...]
# A run of the same binary into the same DIR resumes its stores. The table also goes to
# DIR/SET.table.
set -euo pipefail
cd "$(dirname "$0")/.."
data=$(cd ../shared/data 2>/dev/null && pwd) || { echo "bench_hard: ../shared/data is absent" >&2; exit 1; }
bin=build/voxsphere
out=build/bench_hard
threads=2
sets=()
overrides=()
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) bin=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --set) overrides+=(--set "$2"); shift 2 ;;
    *) sets+=("$1"); shift ;;
  esac
done
[ ${#sets[@]} -gt 0 ] || sets=(repair97 clustered37)
mkdir -p "$out"
echo "bench_hard: $("$bin" --version), $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p')), --threads $threads"

for set in "${sets[@]}"; do
  manifest="$out/$set.csv"
  /usr/bin/python3 - "$data" "$set" "$manifest" <<'PY'
import sys
data, name, manifest = sys.argv[1:4]
rows = []
if name == "clustered37":
    with open("benchmarks/sets/clustered37.csv") as f:
        next(f)
        for line in f:
            path, label = line.strip().rsplit(",", 1)
            rows.append((path, int(label)))
elif name in ("repair97", "repair626"):
    sys.path.insert(0, "scripts")
    from stats_tsv import non_genus0_atlas_labels
    by_file = {}
    for f, label, chi6, filled in non_genus0_atlas_labels(data):
        by_file.setdefault(f, []).append((label, chi6, filled))
    small = 0
    for f in sorted(by_file):
        witness = "hippocampus-whitematter_labels_brain1_" in f
        for label, chi6, filled in by_file[f]:
            if name == "repair626":
                rows.append((f, label))
                continue
            if filled < 30000:
                keep = small % 4 == 0 and (chi6 >= -150 or filled <= 20000 or witness)
                small += 1
                if keep:
                    rows.append((f, label))
elif name == "glands16":
    import os
    import numpy as np
    folder = os.path.join(os.path.dirname(manifest), "glands16")
    os.makedirs(folder, exist_ok=True)
    for a, b, c in [(20, 14, 9), (25, 18, 14), (30, 22, 18), (36, 26, 20)]:
        for sp in [(0.6, 0.6, 4.0), (0.6, 0.6, 3.0), (0.6, 0.6, 1.5), (1.0, 1.0, 1.0)]:
            nx, ny = int(2 * a / sp[0]) + 8, int(2 * a / sp[1]) + 8
            nz = int(2 * max(b, c) * 1.5 / sp[2]) + 6
            z, y, x = np.mgrid[0:nz, 0:ny, 0:nx].astype(float)
            X, Y, Z = (x - nx / 2) * sp[0], (y - ny / 2) * sp[1], (z - nz / 2) * sp[2]
            lobe = 0.15 * np.exp(-((X - 0.5 * a) ** 2 + (Z - 0.3 * c) ** 2) / (0.2 * a * a))
            mask = (X / a) ** 2 + (Y / b) ** 2 + (Z / c) ** 2 <= 1 + lobe
            path = os.path.join(folder, f"gland_{a}x{b}x{c}mm_at_{sp[0]}x{sp[2]}.mha")
            with open(path, "wb") as f:
                f.write((f"ObjectType = Image\nNDims = 3\nDimSize = {nx} {ny} {nz}\n"
                         f"ElementSpacing = {sp[0]} {sp[1]} {sp[2]}\nElementType = MET_UCHAR\n"
                         "ElementDataFile = LOCAL\n").encode())
                f.write(mask.astype(np.uint8).tobytes())
            rows.append((os.path.abspath(path), 1))
    data = ""
else:
    sys.exit(f"bench_hard: unknown set {name} (repair97, clustered37, repair626, glands16)")
with open(manifest, "w") as m:
    m.write("path,label\n")
    for path, label in rows:
        m.write(f"{data}/{path},{label}\n" if data else f"{path},{label}\n")
PY
  store="$out/$set.h5"
  start=$SECONDS
  set +e
  "$bin" run "$manifest" --out "$store" --threads "$threads" --quiet "${overrides[@]}"
  code=$?
  set -e
  wall=$((SECONDS - start))
  "$bin" inspect "$store" --json > "$out/$set.jsonl"
  /usr/bin/python3 - "$out/$set.jsonl" "$set" "$wall" "$code" <<'PY' | tee "$out/$set.table"
import collections, json, sys
path, name, wall, code = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
rows = [json.loads(l) for l in open(path) if l.strip()]
done = [r for r in rows if r["status"] == "done"]
good = [r for r in done if r["flips"] == 0]
def q(v, f):
    v = sorted(v)
    return v[min(len(v) - 1, int(f * (len(v) - 1) + 0.5))] if v else float("nan")
secs = [r["seconds"] for r in rows if r.get("seconds") is not None]
per_vertex = [1e6 * r["seconds"] / r["vertices"] for r in rows
              if r.get("seconds") is not None and r.get("vertices")]
methods = collections.Counter(r["method"] for r in good)
print(f"{name}: {len(rows)} objects, {len(done)} done, {len(good)} good (0 flips), "
      f"{sum(1 for r in good if r['area_distortion'] <= 0.1)} with D_A <= 0.1; "
      f"run wall {wall} s (exit {code})")
print("  methods of the good: " + ", ".join(f"{m} {n}" for m, n in methods.most_common()))
print(f"  seconds per object: median {q(secs, .5):.2f}, p90 {q(secs, .9):.2f}, "
      f"max {q(secs, 1):.2f}, sum {sum(secs):.0f}")
print(f"  microseconds per vertex: median {q(per_vertex, .5):.0f}, p90 {q(per_vertex, .9):.0f}, "
      f"max {q(per_vertex, 1):.0f}")
if good:
    da = [r["area_distortion"] for r in good]
    print(f"  D_A of the good: median {q(da, .5):.3f}, p90 {q(da, .9):.3f}, max {q(da, 1):.3f}")
for r in sorted(rows, key=lambda r: -(r.get("seconds") or 0))[:5]:
    print(f"  slowest: {r['id']} {r.get('vertices')} vertices, {r.get('seconds') or 0:.1f} s, "
          f"{r['status']} {r.get('method')}, D_A {r.get('area_distortion')}")
for r in rows:
    if r["status"] != "done":
        print(f"  failed: {r['id']}: {r.get('failed_stage')}: {r.get('reason')}")
PY
done
