#!/usr/bin/env python3
"""The whole-set log of issue #9's criterion (scripts/repair_shared_data.sh --log).

The 626 non-genus-0 labels take more CPU than one session has, and a session's machine keeps
nothing but the repository: the per-object outcomes are appended to a tab-separated log in the
repository (docs/measurements/repair_whole_set.tsv), one row per object with the commit and the
run arguments that produced it, and a later run leaves out the objects already in the log.

  whole_set_log.py pending LOG DATA MANIFEST_IN MANIFEST_OUT   objects not in LOG
  whole_set_log.py append LOG DATA JSONL COMMIT ARGS            rows of JSONL not in LOG
  whole_set_log.py summary LOG [MANIFEST]                       the criterion over the log
"""
import collections
import csv
import json
import os
import re
import sys

COLUMNS = ["source", "label", "commit", "args", "status", "method", "flips",
           "area_distortion", "repair_dice", "voxels_added", "voxels_removed",
           "handles_before", "vertices", "seconds", "failed_stage", "reason"]


def read_log(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f, delimiter="\t"))


def key(source, label):
    return (source, int(label))


def relative(data, path):
    data = os.path.realpath(data)
    path = os.path.realpath(path)
    return os.path.relpath(path, data) if path.startswith(data + os.sep) else path


def pending(log, data, manifest_in, manifest_out):
    done = {key(r["source"], r["label"]) for r in read_log(log)}
    with open(manifest_in, newline="") as f:
        rows = list(csv.DictReader(f))
    left = [r for r in rows if key(relative(data, r["path"]), r["label"]) not in done]
    with open(manifest_out, "w") as f:
        f.write("path,label\n")
        for r in left:
            f.write(f'{r["path"]},{r["label"]}\n')
    print(f"whole-set log {log}: {len(rows) - len(left)} of {len(rows)} objects logged, "
          f"{len(left)} left: {manifest_out}")


def clean(text):
    return re.sub(r"[\t\r\n]+", " ", str(text))[:300]


def append(log, data, jsonl, commit, args):
    logged = {key(r["source"], r["label"]) for r in read_log(log)}
    new = []
    for line in open(jsonl):
        if not line.strip():
            continue
        j = json.loads(line)
        source = relative(data, j["source"])
        if key(source, j["label"]) in logged:
            continue
        logged.add(key(source, j["label"]))
        new.append({
            "source": source, "label": j["label"], "commit": commit, "args": clean(args),
            "status": j["status"], "method": j.get("method", ""), "flips": j.get("flips", ""),
            "area_distortion": j.get("area_distortion", ""),
            "repair_dice": j.get("repair_dice", ""),
            "voxels_added": j.get("repair_voxels_added", ""),
            "voxels_removed": j.get("repair_voxels_removed", ""),
            "handles_before": j.get("repair_handles_before", ""),
            "vertices": j.get("vertices", ""), "seconds": j.get("seconds", ""),
            "failed_stage": j.get("failed_stage", ""), "reason": clean(j.get("reason", "")),
        })
    fresh = not os.path.exists(log)
    os.makedirs(os.path.dirname(os.path.abspath(log)), exist_ok=True)
    with open(log, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, delimiter="\t", lineterminator="\n")
        if fresh:
            w.writeheader()
        w.writerows(new)
    print(f"whole-set log {log}: {len(new)} objects appended ({len(logged)} in all)")


def good(r):
    try:
        return (r["status"] == "done" and int(r["flips"]) == 0 and
                float(r["repair_dice"] or 0) >= 0.97)
    except ValueError:
        return False


def summary(log, manifest=None):
    rows = read_log(log)
    total = len(rows)
    if manifest:
        with open(manifest, newline="") as f:
            total = sum(1 for _ in csv.DictReader(f))
    g = [r for r in rows if good(r)]
    print(f"logged {len(rows)} of {total} objects; genus 0 with Dice >= 0.97 and mapped with "
          f"0 flips: {len(g)} ({100.0 * len(g) / max(1, len(rows)):.1f} % of the logged, "
          f"{100.0 * len(g) / max(1, total):.1f} % of {total})")
    print("commits:", dict(collections.Counter(r["commit"] for r in rows)))
    print("methods of the good:", dict(collections.Counter(r["method"] for r in g)))
    flipped = [r for r in rows if r["status"] == "done" and r["flips"] not in ("", "0")]
    print(f"done with flips: {len(flipped)}",
          " ".join(f'{r["source"]}:{r["label"]}({r["flips"]})' for r in flipped))
    reasons = collections.Counter()
    for r in rows:
        if r["status"] != "done":
            k = re.sub(r"\d+(\.\d+)?(e-?\d+)?", "N", f'{r["failed_stage"]}: {r["reason"]}')
            reasons[k[:110]] += 1
    for k, n in reasons.most_common():
        print(f"{n:6d}  {k}")
    da = sorted(float(r["area_distortion"]) for r in g if r["area_distortion"])
    if da:
        q = lambda p: da[min(len(da) - 1, int(p * len(da)))]
        print(f"D_A of the good: median {q(0.5):.3f}, 90th percentile {q(0.9):.3f}, "
              f"max {da[-1]:.3f}; <= 0.1: {sum(1 for d in da if d <= 0.1)}")
    sec = sorted(float(r["seconds"]) for r in rows if r["seconds"])
    if sec:
        print(f"seconds per object (wall): median {sec[len(sec) // 2]:.1f}, max {sec[-1]:.0f}, "
              f"sum {sum(sec):.0f}")


if __name__ == "__main__":
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "pending" and len(sys.argv) == 6:
        pending(*sys.argv[2:])
    elif cmd == "append" and len(sys.argv) == 7:
        append(*sys.argv[2:])
    elif cmd == "summary" and len(sys.argv) in (3, 4):
        summary(*sys.argv[2:])
    else:
        sys.exit(__doc__)
