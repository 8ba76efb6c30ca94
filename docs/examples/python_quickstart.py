"""voxsphere from Python: a NIfTI label map -> three objects -> a reconstruction and a PCA.

    PYTHONPATH=build/python /usr/bin/python3 docs/examples/python_quickstart.py [LABELMAP] [OUT.png]

Reads the label map with nibabel (default: the JHU white-matter atlas at 2 mm of
../shared/data), parameterizes three labels, and draws the voxel surface of the first beside
its degree-10 SPHARM reconstruction, and the three descriptors' first two principal components,
to OUT.png (default python_quickstart.png).
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import nibabel as nib
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

import voxsphere

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parents[1] / ".." / "shared" / "data" / "debian-mricron-data" / \
    "JHU-WhiteMatter-labels-2mm.nii.gz"
LABELS = {3: "genu of corpus callosum", 5: "splenium of corpus callosum",
          15: "cerebral peduncle R"}


def draw_mesh(ax, vertices, triangles, title, color):
    faces = vertices[triangles]
    normals = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-30
    light = np.clip(normals @ np.array([0.4, -0.5, 0.77]), 0.15, 1.0)
    ax.add_collection3d(Poly3DCollection(faces, facecolors=np.outer(light, color),
                                         edgecolor="none"))
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    for axis, c in zip("xyz", centre):
        getattr(ax, f"set_{axis}lim")(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()


def main():
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("python_quickstart.png")
    img = nib.load(str(path))
    labels = np.asanyarray(img.dataobj)              # axis 0 = x, as the command line reads it
    frame = voxsphere.frame_from_nifti(img)  # spacing, origin, direction (LPS, mm)

    results = {}
    for label, name in LABELS.items():
        r = voxsphere.parameterize(labels, **frame, label=label)
        results[label] = r
        print(f"label {label:3d} {name:28s} {len(r.vertices):6d} vertices  "
              f"flips {r.metrics['flips']}  D_A {r.metrics['area_distortion']:.3f}  "
              f"{r.method}  rms(L10) {r.metrics['reconstruction_rms_L10']:.2f} mm")

    first = next(iter(LABELS))
    r = results[first]
    verts, tris = r.reconstruct(10, level=5)

    descriptors = np.array([results[l].descriptor for l in LABELS], dtype=np.float64)
    centred = descriptors - descriptors.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    pcs = centred @ vt[:2].T
    explained = s[:2] ** 2 / np.sum(s**2)

    fig = plt.figure(figsize=(12, 4.2))
    draw_mesh(fig.add_subplot(1, 3, 1, projection="3d"), r.vertices, r.triangles,
              f"label {first}: voxel surface ({len(r.vertices)} vertices)", (0.55, 0.65, 0.8))
    draw_mesh(fig.add_subplot(1, 3, 2, projection="3d"), verts, tris,
              f"label {first}: SPHARM reconstruction, degree 10", (0.85, 0.6, 0.45))
    ax = fig.add_subplot(1, 3, 3)
    for (label, name), (x, y) in zip(LABELS.items(), pcs):
        ax.scatter(x, y, s=60)
        ax.annotate(f"{label}: {name}", (x, y), textcoords="offset points", xytext=(6, 6),
                    fontsize=8)
    ax.set_xlabel(f"PC 1 ({100 * explained[0]:.0f} %)")
    ax.set_ylabel(f"PC 2 ({100 * explained[1]:.0f} %)")
    ax.set_title("descriptor PCA (rotation-invariant)", fontsize=9)
    ax.margins(0.4)
    fig.suptitle(f"{path.name} (voxsphere {voxsphere.__version__})", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
