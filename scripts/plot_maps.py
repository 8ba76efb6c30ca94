#!/usr/bin/python3
"""Pictures of one object's sphere maps (thesis Fig. 2.3b and Fig. 3.3c / 3.5e).

For each store given as LABEL=STORE.h5 (e.g. one run per param.method, with or without the
optimizer), draws the object's map in the (phi, theta) plane with the surface's edges, and puts
the log10 plot of its sorted spherical triangle areas (relative to 4 pi / F) on one chart.

    /usr/bin/python3 scripts/plot_maps.py --id protrusions \
        harmonic=h.h5 convex=c.h5 optimized=o.h5 --out DIR

Needs Debian's python3-numpy, python3-h5py and python3-matplotlib (use /usr/bin/python3).
Writes DIR/<id>.<label>.map.png and DIR/<id>.areas.png.
"""
import argparse
import os
import sys

try:
    import h5py
    import numpy as np
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
except ImportError as e:  # pragma: no cover
    sys.exit(f"plot_maps: {e}; install python3-numpy python3-h5py python3-matplotlib "
             "and run with /usr/bin/python3")


def object_arrays(f, i):
    """Arrays of index row i of an open store: surface vertices and triangles, the sphere map
    (points, theta, phi) and the method, as a dict (docs/store_format.md)."""
    ix = f["index"]

    def part(name, offset, count):
        o, c = int(ix[offset][i]), int(ix[count][i])
        return f[name][o:o + c]

    return {
        "vertices": part("surface/vertices", "vertex_offset", "vertices"),
        "triangles": part("surface/triangles", "triangle_offset", "triangles"),
        "sphere": part("sphere/points", "sphere_offset", "sphere_count"),
        "theta": part("sphere/theta", "theta_offset", "theta_count"),
        "phi": part("sphere/phi", "phi_offset", "phi_count"),
        "method": ix["method"].asstr()[i],
    }


def load(path, object_id):
    with h5py.File(path, "r") as f:
        ix = f["index"]
        n = min(d.shape[0] for d in ix.values())
        ids = list(ix["id"].asstr()[:n])
        if object_id not in ids:
            sys.exit(f"plot_maps: {path}: no object '{object_id}'")
        i = ids.index(object_id)
        a = object_arrays(f, i)
        if ix["status"].asstr()[i] != "done":
            # A failed object keeps the map it had (e.g. a harmonic map with flips): drawn, so
            # that the picture shows what failed; without a map there is nothing to draw.
            reason = ix["reason"].asstr()[i]
            if len(a["sphere"]) == 0 or len(a["theta"]) == 0:
                sys.exit(f"plot_maps: {path}: object '{object_id}' failed without a map: {reason}")
            print(f"plot_maps: {path}: object '{object_id}' failed ({reason}); its map is drawn",
                  file=sys.stderr)
    return a["triangles"], a["sphere"], a["theta"], a["phi"], a["method"]


def spherical_areas(u, tri):
    a, b, c = u[tri[:, 0]], u[tri[:, 1]], u[tri[:, 2]]
    det = np.einsum("ij,ij->i", a, np.cross(b - a, c - a))  # as engine::orientation
    den = 1 + (a * b).sum(1) + (b * c).sum(1) + (c * a).sum(1)
    return 2 * np.arctan2(np.abs(det), den), det


def draw_map(ax, tri, theta, phi, linewidth=0.2):
    """The map's edges in the (phi, theta) plane (Fig. 2.3b): dense clusters show as dark."""
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    edges = edges[edges[:, 0] < edges[:, 1]]
    seg = np.stack([np.stack([phi[edges[:, 0]], theta[edges[:, 0]]], 1),
                    np.stack([phi[edges[:, 1]], theta[edges[:, 1]]], 1)], 1)
    # Edges across the date line would span the plot: leave them out, as Fig. 2.3b does.
    seg = seg[np.abs(seg[:, 0, 0] - seg[:, 1, 0]) < np.pi]
    ax.add_collection(LineCollection(seg, linewidths=linewidth, colors="k"))
    ax.set_xlim(0, 2 * np.pi)
    ax.set_ylim(np.pi, 0)
    ax.set_xlabel("φ")
    ax.set_ylabel("θ")


def sorted_relative_areas(u, tri):
    """Spherical triangle areas relative to 4 pi / F, sorted (Fig. 3.3c), and the flip count."""
    e, det = spherical_areas(u, tri)
    return np.sort(e / (4 * np.pi / len(tri))), int((det <= 0).sum())


def plot_map(tri, theta, phi, title, path):
    fig, ax = plt.subplots(figsize=(10, 5))
    draw_map(ax, tri, theta, phi)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--id", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("maps", nargs="+", help="LABEL=STORE.h5")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 5))
    for spec in args.maps:
        label, _, path = spec.partition("=")
        if not path:
            sys.exit(f"plot_maps: '{spec}' is not LABEL=STORE.h5")
        tri, u, theta, phi, method = load(path, args.id)
        rel, flips = sorted_relative_areas(u, tri)
        ax.plot(np.log10(np.maximum(rel, 1e-300)),
                label=f"{label} ({method}; min {rel[0]:.1e}, {flips} flips)")
        plot_map(tri, theta, phi, f"{args.id}: {label} ({method})",
                 os.path.join(args.out, f"{args.id}.{label}.map.png"))
    ax.set_xlabel("triangles, sorted by spherical area")
    ax.set_ylabel("log₁₀ (E_t / (4π/F))")
    ax.set_title(f"{args.id}:\nsorted spherical triangle areas (Fig. 3.3c)")
    ax.legend()
    fig.tight_layout()
    out = os.path.join(args.out, f"{args.id}.areas.png")
    fig.savefig(out, dpi=150)
    print(out)


if __name__ == "__main__":
    main()
