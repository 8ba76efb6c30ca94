#!/usr/bin/env bash
# Runs voxsphere on every image of ../shared/data and summarizes the outcome per object:
# done / failed, with failure reasons grouped. Usage: scripts/run_shared_data.sh [OUT_DIR] [run args]
set -euo pipefail
cd "$(dirname "$0")/.."
data=../shared/data
[ -d "$data" ] || { echo "run_shared_data: $data is absent" >&2; exit 1; }
out=${1:-build/shared_data_run}
shift || true
mkdir -p "$out"
store="$out/all.h5"
set +e
build/voxsphere run "$data" --out "$store" --overwrite --quiet "$@"
code=$?
set -e
echo "voxsphere run exit code: $code"
build/voxsphere inspect "$store" --json > "$out/all.jsonl"
python3 - "$out/all.jsonl" <<'PY'
import collections, json, re, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
done = [r for r in rows if r["status"] == "done"]
failed = [r for r in rows if r["status"] != "done"]
print(f"objects: {len(rows)}, done: {len(done)}, failed: {len(failed)}")
flipped = [r for r in done if r["flips"] > 0]
print(f"done with flips > 0 (harmonic map not bijective): {len(flipped)}")
reasons = collections.Counter()
for r in failed:
    key = re.sub(r"\d+", "N", f'{r["failed_stage"]}: {r["reason"]}')
    key = re.sub(r"\(N,N,N\)", "(…)", key)
    key = re.sub(r"/\S+", "<file>", key)
    reasons[key[:150]] += 1
for k, n in reasons.most_common():
    print(f"{n:6d}  {k}")
PY
