#!/usr/bin/env python3
"""The retrieval benchmark: does a descriptor find an object's left/right partner, and an
object's rotated and resampled copy, as its nearest other object?

For each set (a label atlas of ../shared/data with left/right label names) the script runs
`voxsphere run` into OUT/<set>.h5 (resumed when it exists), pairs the labels by name (suffixes
_L/_R, tokens left/right), and counts, for every lateralized object, whether its partner is the
nearest other object of the same atlas under each descriptor. The copies task writes, for a
sample of objects of the first set, a copy at a random rotation and at another voxel size and
anisotropy (nearest-neighbour resampling, scipy.ndimage), runs them with the atlas into
OUT/copies.h5, and counts how often the nearest object of the atlas + copies to a copy is its
original.

Descriptors (the same objects for every descriptor, so the comparison is made in one run). The
stores are written with the binary's default config (descriptors.kind = aligned); the engine's
descriptor kinds are computed from the stores by the Python API (voxsphere.Store.describe: the
pipeline's descriptors stage on the stored surface and coefficients) and compared with the
search's distance (the minimum over the sign patterns of the aligned frame: all 8 for the
left/right partners, which are mirror images, the 4 rotations for the copies); for the default
kind the partners' rank 1 is also taken from Store.query(id, mirror=True) and must agree, and
the refined re-ranking is Store.query(id, refine=10) (voxsphere query --refine 10):
  aligned (default) the stored descriptor matrix: ellipsoid-aligned coefficients of degrees
                    1..3 / size, 4 ln size and 0.75 x the five numbers (descriptors.kind)
  aligned 3, no five   descriptors.shape_weight = 0
  aligned 5         descriptors.aligned_degree = 5
  normalized energies  descriptors.kind = normalized_energies (4 ln size, |C_l| / size, l = 1..10)
  singular values   descriptors.kind = singular_values (the former default, 30 numbers), l2;
                    and the same with each dimension standardized over the set
Baselines, computed here:
  five numbers      log volume, log area, log of the 3 PCA eigenvalues of the vertices
  closest point     PCA-aligned surfaces (400 vertices each, scaled by sqrt(A / 4 pi)),
                    symmetric mean closest-point distance, the 8 axis flips allowed
                    (reflections included)
size = (3 V / 4 pi)^(1/3), V the voxel volume (the voxel surface's area changes with rotation
and voxel size).

Usage: scripts/bench_retrieval.py [--bin VOXSPHERE] [--python DIR] [--out DIR] [--copies N]
                                  [--threads N]
Prints one table (rank-1 hits / objects per set) and writes it to OUT/retrieval.table.
"""
import argparse
import itertools
import os
import re
import subprocess
import sys

import h5py
import numpy as np

SETS = [
    ("aal", "debian-mricron-data/aal.nii.gz", "debian-mricron-data/aal.nii.txt"),
    ("thalamus", "cobralab-atlases/colin27-subcortical_labels_thalamus-subdivisions.mnc",
     "cobralab-atlases/colin27-subcortical_label-names-thalamus-subdivisions.csv"),
    ("totalseg", "totalsegmentator-examples/example_seg.nii.gz",
     "totalsegmentator-examples/names_total.txt"),
    ("jhu", "debian-mricron-data/JHU-WhiteMatter-labels-1mm.nii.gz",
     "debian-mricron-data/JHU-WhiteMatter-labels-1mm.nii.txt"),
]


def text(x):
    return x.decode() if isinstance(x, bytes) else str(x)


def read_names(path):
    """label -> name from 'label name ...' or 'label,name' lines."""
    names = {}
    with open(path, errors="replace") as f:
        for line in f:
            line = line.strip()
            parts = line.split(",", 1) if "," in line else line.split()
            if len(parts) >= 2 and parts[0].strip().isdigit():
                names[int(parts[0])] = parts[1].strip()
    return names


def side_key(name):
    """(name without its side, 'L' | 'R'), or None for a label without a side."""
    m = re.match(r"^(.*)_([LR])$", name)
    if m:
        return m.group(1), m.group(2)
    tokens = re.split(r"([_\-\s])", name)
    for k, w in enumerate(tokens):
        if w.lower() in ("left", "right"):
            side = "L" if w.lower() == "left" else "R"
            tokens[k] = "*"
            return "".join(tokens), side
    return None


def load_store(path, names=None):
    """The done objects of a store: id, label, coefficients, normalized coefficients, stored
    descriptor, surface area and volume, the vertices, and the store (voxsphere.Store)."""
    import voxsphere
    store = voxsphere.Store(path)
    objs = []
    with h5py.File(path, "r") as f:
        ix = f["index"]
        n = len(ix["id"])
        ids = [text(x) for x in ix["id"][:]]
        status = [text(x) for x in ix["status"][:]]
        deg = ix["sh_degree"][:]
        co, no, nc = ix["coefficient_offset"][:], ix["normalized_offset"][:], ix["normalized_count"][:]
        vo, vc = ix["vertex_offset"][:], ix["vertices"][:]
        area, vol, label = ix["surface_area"][:], ix["voxel_volume"][:], ix["label"][:]
        desc = f["descriptors/matrix"][:]
        ro, rc = ix["recon_offset"][:], ix["recon_count"][:]
        rdeg, rarea = f["reconstruction/degree"][:], f["reconstruction/mesh_area"][:]
        for i in range(n):
            if status[i] != "done":
                continue
            objs.append(dict(
                store=store, id=ids[i], label=int(label[i]), degree=int(deg[i]),
                C=f["sh/coefficients"][co[i]:co[i] + (deg[i] + 1) ** 2],
                N=f["sh/normalized_coefficients"][no[i]:no[i] + nc[i]],
                desc=np.asarray(desc[i], float), area=float(area[i]), volume=float(vol[i]),
                # the area of the highest-degree reconstruction (an icosphere mesh): smooth,
                # so it does not grow with the voxel staircase as the surface's area does
                # (an object fitted below the lowest error degree has none: its own area)
                smooth_area=float(rarea[ro[i] + np.argmax(rdeg[ro[i]:ro[i] + rc[i]])])
                if rc[i] > 0 else float(area[i]),
                V=f["surface/vertices"][vo[i]:vo[i] + vc[i]]))
    return objs


def partner_pairs(objs, names):
    by = {}
    for i, o in enumerate(objs):
        k = side_key(names.get(o["label"], ""))
        if k:
            by.setdefault(k[0], {})[k[1]] = i
    pairs = {}
    for sides in by.values():
        if "L" in sides and "R" in sides:
            pairs[sides["L"]] = sides["R"]
            pairs[sides["R"]] = sides["L"]
    return pairs


def l2_matrix(X):
    X = np.asarray(X, float)
    sq = (X * X).sum(1)
    return np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * X @ X.T, 0.0))


def five_numbers(o):
    V = o["V"] - o["V"].mean(0)
    ev = np.linalg.eigvalsh(np.cov(V.T))
    return np.array([np.log(o["volume"]), np.log(o["area"])] + list(np.log(np.maximum(ev, 1e-12))))


def closest_point_distances(objs, points=400, seed=1):
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(seed)
    P = []
    for o in objs:
        V = o["V"]
        c = V.mean(0)
        _, U = np.linalg.eigh(np.cov((V - c).T))
        X = V[rng.choice(len(V), size=min(points, len(V)), replace=False)] - c
        P.append((X @ U[:, ::-1]) / np.sqrt(o["area"] / (4 * np.pi)))  # as the baseline was
    trees = [cKDTree(p) for p in P]
    flips = [np.array(s, float) for s in itertools.product([1, -1], repeat=3)]
    n = len(objs)
    D = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            best = np.inf
            for f in flips:
                q = P[j] * f
                best = min(best, trees[i].query(q)[0].mean() + cKDTree(q).query(P[i])[0].mean())
            D[i, j] = D[j, i] = best
    return D


# The engine's descriptor kinds compared (name, descriptors.* settings for Store.describe;
# None: the stored matrix).
KINDS = [
    ("aligned (default)", None),
    ("aligned 3, no five", {"shape_weight": 0}),
    ("aligned 5", {"aligned_degree": 5}),
    ("normalized energies", {"kind": "normalized_energies"}),
    ("singular values", {"kind": "singular_values"}),
]
PROPER = [0, 3, 5, 6]  # the sign patterns that are rotations (Store.describe's factor rows)


def describe_all(objs):
    """Per kind: the descriptor rows (n, D) and the 8 sign-pattern diagonals (8, D)."""
    out = {}
    for name, settings in KINDS:
        rows, factors = [], None
        for o in objs:
            d, f = o["store"].describe(o["id"], **(settings or {}))
            if settings is None:
                # The stored row is what the pipeline wrote; describe recomputes it.
                assert np.allclose(d, o["desc"], rtol=1e-5, atol=1e-5), o["id"]
                d = o["desc"]
            rows.append(d)
            factors = f
        out[name] = (np.array(rows, float), np.asarray(factors, float))
    return out


def pattern_distances(X, factors, patterns):
    """min over the patterns p of |T_p x_i - x_j| (T_p = diag(factors[p])), all pairs."""
    best = np.full((len(X), len(X)), np.inf)
    sq = (X * X).sum(1)
    for p in patterns:
        Y = X * factors[p][None, :]
        best = np.minimum(best, np.maximum(sq[:, None] + sq[None, :] - 2 * Y @ X.T, 0.0))
    return np.sqrt(best)


def descriptor_distances(objs, mirror):
    five = l2_matrix([five_numbers(o) for o in objs])
    out = {}
    for name, (X, factors) in describe_all(objs).items():
        if name == "singular values":
            std = (X - X.mean(0)) / np.where(X.std(0) > 0, X.std(0), 1.0)
            out[name + " (l2)"] = l2_matrix(X)
            out[name + ", standardized"] = l2_matrix(std)
            continue
        out[name] = pattern_distances(X, factors, range(8) if mirror else PROPER)
    out["five numbers"] = five
    out["closest point"] = closest_point_distances(objs)
    return out


def query_rank1(store_path, objs, pairs, mirror, refine=0):
    """Rank-1 hits through the search itself (Store.query; the copies' store holds the atlas)."""
    import voxsphere
    store = voxsphere.Store(store_path)
    hits = 0
    for i, j in pairs.items():
        found = [h for h, _ in store.query(objs[i]["id"], k=2, mirror=mirror, refine=refine)
                 if h != objs[i]["id"]]
        hits += int(found[0] == objs[j]["id"])
    return hits


REFINED = "aligned (default), refined (query --refine 10)"


def rank1(D, pairs):
    hits = 0
    for i, j in pairs.items():
        d = D[i].copy()
        d[i] = np.inf
        hits += int(np.argmin(d) == j)
    return hits


def run(binary, inputs, store, threads):
    subprocess.run([binary, "run", *inputs, "--out", store, "--threads", str(threads), "--quiet"],
                   check=False)


def write_copies(data, src, folder, count, seed):
    """`count` labels of `src`, each at a random rotation and a random voxel size and anisotropy
    (0.7–1.6 mm per axis), resampled nearest-neighbour; one NIfTI per copy, named by label."""
    import nibabel as nib
    from scipy import ndimage
    from scipy.spatial.transform import Rotation
    img = nib.load(os.path.join(data, src))
    labels_img = np.asarray(img.dataobj).astype(np.int32)
    zooms = np.array(img.header.get_zooms()[:3], float)
    present = [int(v) for v in np.unique(labels_img) if v != 0]
    rng = np.random.default_rng(seed)
    chosen = sorted(rng.choice(present, size=min(count, len(present)), replace=False))
    os.makedirs(folder, exist_ok=True)
    paths = {}
    for label in chosen:
        mask = labels_img == label
        idx = np.argwhere(mask)
        lo, hi = idx.min(0) - 2, idx.max(0) + 3
        lo = np.maximum(lo, 0)
        sub = mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
        R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        new_zooms = rng.uniform(0.7, 1.6, size=3)
        # Output voxel q (new spacing) maps to physical R·(q·z' − c') + c and to input voxel
        # (that)/z: the matrix and offset of scipy's affine_transform (input = M q + o).
        extent = np.array(sub.shape) * zooms
        out_shape = np.ceil(np.sqrt(3) * extent.max() / new_zooms).astype(int) + 2
        c_in = (np.array(sub.shape) - 1) / 2 * zooms
        c_out = (out_shape - 1) / 2 * new_zooms
        M = (R / zooms[:, None]) * new_zooms[None, :]
        offset = (c_in - R @ c_out) / zooms
        res = ndimage.affine_transform(sub.astype(np.uint8), M, offset=offset,
                                       output_shape=tuple(out_shape), order=0)
        affine = np.diag(list(new_zooms) + [1.0])
        path = os.path.join(folder, f"copy_label{label}.nii.gz")
        nib.save(nib.Nifti1Image(res.astype(np.uint8), affine), path)
        paths[label] = path
    return paths


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="build/voxsphere")
    ap.add_argument("--out", default="build/bench_retrieval")
    ap.add_argument("--copies", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--python", default="build/python",
                    help="folder of the voxsphere Python package (the build's)")
    args = ap.parse_args()
    sys.path.insert(0, os.path.abspath(args.python))
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    data = os.path.join(root, "..", "shared", "data")
    if not os.path.isdir(data):
        sys.exit("bench_retrieval: ../shared/data is absent")
    os.makedirs(args.out, exist_ok=True)
    version = subprocess.run([args.bin, "--version"], capture_output=True, text=True).stdout.strip()
    columns, table = [], {}
    for name, image, names_file in SETS:
        store = os.path.join(args.out, f"{name}.h5")
        run(args.bin, [os.path.join(data, image)], store, args.threads)
        objs = load_store(store)
        pairs = partner_pairs(objs, read_names(os.path.join(data, names_file)))
        columns.append((f"{name} partners", len(pairs)))
        for desc, D in descriptor_distances(objs, mirror=True).items():
            table.setdefault(desc, []).append(rank1(D, pairs))
        via_query = query_rank1(store, objs, pairs, mirror=True)
        if via_query != table["aligned (default)"][-1]:
            sys.exit(f"bench_retrieval: {name}: Store.query finds {via_query} partners, the "
                     f"script's distance {table['aligned (default)'][-1]}")
        table.setdefault(REFINED, []).append(query_rank1(store, objs, pairs, True, refine=10))
    if args.copies > 0:
        name, image, _ = SETS[0]
        folder = os.path.join(args.out, "copies")
        paths = write_copies(data, image, folder, args.copies, seed=7)
        # One store of the atlas and its copies, so that the search itself can be asked.
        store = os.path.join(args.out, "copies.h5")
        run(args.bin, [os.path.join(data, image), folder], store, args.threads)
        objs = load_store(store)
        label_of = {os.path.basename(p): l for l, p in paths.items()}
        atlas = {o["label"]: i for i, o in enumerate(objs) if not o["id"].startswith("copy_")}
        pairs = {}
        for i, c in enumerate(objs):
            if not c["id"].startswith("copy_"):
                continue
            # The id of a one-label file is its name, else the name + "_label<value>".
            label = label_of.get(c["id"] + ".nii.gz",
                                 label_of.get(c["id"].rsplit("_label", 1)[0] + ".nii.gz"))
            if label is not None and label in atlas:
                pairs[i] = atlas[label]
        columns.append(("copies", len(pairs)))
        for desc, D in descriptor_distances(objs, mirror=False).items():
            table.setdefault(desc, []).append(rank1(D, pairs))
        table.setdefault(REFINED, []).append(query_rank1(store, objs, pairs, False, refine=10))
    lines = [f"bench_retrieval: {version}; rank-1 hits (nearest other object)",
             "| descriptor | " + " | ".join(f"{c} ({n})" for c, n in columns) + " |",
             "|---|" + "---|" * len(columns)]
    for desc, hits in table.items():
        lines.append(f"| {desc} | " + " | ".join(str(h) for h in hits) + " |")
    out = "\n".join(lines)
    print(out)
    with open(os.path.join(args.out, "retrieval.table"), "w") as f:
        f.write(out + "\n")


if __name__ == "__main__":
    main()
