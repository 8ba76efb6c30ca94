#!/usr/bin/env bash
# Issue #9's criterion on the whole set: every label of ../shared/data/cobralab-atlases and
# debian-mricron-data/aal.nii.gz that STATS.tsv calls not genus 0 (g0 = 0; 626 objects) through
# `voxsphere run` with the default config (param.method=auto, repair.mode=minimal), then the
# outcome grouped: done with 0 flips and Dice >= 0.97, failures by reason. Resumable: run it
# again with the same arguments and it continues the store. Hours on 2 cores (README "Topology
# repair"); tests/stages/repair_shared_data_slow_test.cpp maps a fixed sample of the set.
#
# With --log TSV (the repository's docs/measurements/repair_whole_set.tsv): the objects already
# in the log are left out, and the run's outcomes are appended to it with the commit and the run
# arguments (scripts/whole_set_log.py), so that the set is measured over several sessions whose
# machines keep only the repository. Stop a long run by killing its `voxsphere run` process: the
# script then logs what the store holds.
# Usage: scripts/repair_shared_data.sh [--log TSV] [OUT_DIR] [run args, e.g. --threads 1]
set -euo pipefail
cd "$(dirname "$0")/.."
data=$(cd ../shared/data 2>/dev/null && pwd) || { echo "repair_shared_data: ../shared/data is absent" >&2; exit 1; }
log=""
if [ "${1:-}" = "--log" ]; then log=$2; shift 2; fi
out=${1:-build/repair_shared_data}
shift || true
mkdir -p "$out"
manifest="$out/manifest.csv"
# The binary and its commit as of the start (a rebuild during the run does not change them).
commit=$(git rev-parse --short=12 HEAD)$(git diff --quiet HEAD -- engine stages io apps configs || echo "+dirty")
cp build/voxsphere "$out/voxsphere"
# Files with fewer target voxels first, labels by size within a file (early progress).
/usr/bin/python3 - "$data" "$manifest" <<'PY'
import collections, sys
sys.path.insert(0, "scripts")
from stats_tsv import non_genus0_atlas_labels
data, manifest = sys.argv[1], sys.argv[2]
rows = [(f, label, filled) for f, label, _, filled in non_genus0_atlas_labels(data)]
total = collections.Counter()
for f, _, v in rows:
    total[f] += v
rows.sort(key=lambda r: (total[r[0]], r[0], r[2]))
with open(manifest, "w") as m:
    m.write("path,label\n")
    for f, label, _ in rows:
        m.write(f"{data}/{f},{label}\n")
print(f"{len(rows)} objects in {len(total)} files: {manifest}")
PY
store="$out/repair.h5"
run_manifest=$manifest
if [ -n "$log" ]; then
  run_manifest="$out/pending.csv"
  /usr/bin/python3 scripts/whole_set_log.py pending "$log" "$data" "$manifest" "$run_manifest"
fi
set +e
"$out/voxsphere" run "$run_manifest" --out "$store" --quiet "$@"
code=$?
set -e
echo "voxsphere run exit code: $code"
# A killed run leaves committed objects in the store's .parts: merge them first.
"$out/voxsphere" compact "$store" >/dev/null 2>&1 || true
"$out/voxsphere" inspect "$store" --json > "$out/repair.jsonl"
if [ -n "$log" ]; then
  /usr/bin/python3 scripts/whole_set_log.py append "$log" "$data" "$out/repair.jsonl" "$commit" "$*"
  /usr/bin/python3 scripts/whole_set_log.py summary "$log" "$manifest"
  exit 0
fi
/usr/bin/python3 - "$out/repair.jsonl" <<'PY'
import collections, json, re, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
good = [r for r in rows if r["status"] == "done" and r["flips"] == 0 and (r.get("repair_dice") or 0) >= 0.97]
print(f"objects: {len(rows)}; genus 0 with Dice >= 0.97 and mapped with 0 flips: {len(good)} "
      f"({100.0 * len(good) / max(1, len(rows)):.1f} %)")
print("methods of those:", dict(collections.Counter(r["method"] for r in good)))
reasons = collections.Counter()
for r in rows:
    if r["status"] == "done":
        continue
    key = re.sub(r"\d+(\.\d+)?", "N", f'{r["failed_stage"]}: {r["reason"]}')
    key = re.sub(r"\((?:minimal|fill|cut)[^)]*\)", "", key)
    reasons[key[:120]] += 1
for k, n in reasons.most_common():
    print(f"{n:6d}  {k}")
PY
