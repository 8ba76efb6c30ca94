#!/usr/bin/python3
"""Draws the pictures of a voxsphere report and writes its HTML page (issue #10).

Called by `voxsphere report STORE --out DIR`, which writes DIR/report.json (the objects'
`inspect --json` rows, the reconstruction meshes and harmonic maps it evaluated in DIR/meshes/)
before running this script:

    /usr/bin/python3 scripts/report.py DIR/report.json

Writes DIR/img/<object>.*.png and DIR/index.html (opens from disk: no server, no network).
Per object and per map it has (the stored map, and the harmonic initial map when the stored one
is not that map): the surface coloured by the per-triangle area ratio r_t (log10, one colour
scale per object) beside the sphere map from two opposite sides; the map in the (phi, theta)
plane (Fig. 2.3b); one chart of the sorted spherical areas of all maps (Fig. 3.3c); the
original surface beside the reconstructions at three degrees (Fig. 2.1, 3.2); the trade-off of
area distortion D_A against the fit's RMS (degree 20, or the highest error degree) at the vertices
and at the held-back triangle centroids, for the store's objects and per object (its stored map,
the harmonic map, the same object in the compared stores, the store's other objects behind).
Needs Debian's python3-numpy, python3-h5py and python3-matplotlib (run with /usr/bin/python3).
"""
import base64
import html
import json
import math
import os
import sys
import time

try:
    import h5py
    import numpy as np
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
except ImportError as e:  # pragma: no cover
    print(f"report.py: {e}; install Debian's python3-numpy python3-h5py python3-matplotlib "
          "(apt-get install python3-numpy python3-h5py python3-matplotlib) and run with "
          "/usr/bin/python3", file=sys.stderr)
    sys.exit(4)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import plot_maps  # noqa: E402  (the (phi, theta) map and sorted areas, shared)
import compare  # noqa: E402  (the comparison's table and pictures, shared)

DPI = 100
# Figure sizes in inches at DPI: the page gives every picture its size in pixels.
SIZE_SURFACE_SPHERE = (15.0, 4.0)
SIZE_PHI_THETA = (10.0, 5.0)
SIZE_AREAS = (8.0, 4.5)
SIZE_RECONSTRUCTIONS = (13.0, 3.6)
SIZE_TRADEOFF = (8.0, 5.5)
MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]
# Triangles drawn per 3D panel at most: larger meshes are decimated for display only.
DISPLAY_TRIANGLES = 16000
CMAP = "viridis"  # compressed triangles (clusters, r << 1) dark, expanded ones bright
# Objects are drawn in their principal frame (longest axis across, second up, the viewer
# looking almost along the shortest): the view shows the most of the shape.
ELEV, AZIM = 25.0, -65.0
ZOOM = 1.3  # mplot3d leaves wide margins around its box


def read_ply(path):
    """The binary little-endian PLY of voxsphere's io::write_mesh (double x y z; uchar 3 +
    int32 faces): vertices (V, 3) and triangles (F, 3)."""
    with open(path, "rb") as f:
        nv = nf = 0
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: no end_header")
            words = line.decode("ascii").split()
            if words[:2] == ["element", "vertex"]:
                nv = int(words[2])
            elif words[:2] == ["element", "face"]:
                nf = int(words[2])
            elif words and words[0] == "format" and words[1] != "binary_little_endian":
                raise ValueError(f"{path}: not binary little-endian")
            elif words == ["end_header"]:
                break
        v = np.frombuffer(f.read(24 * nv), dtype="<f8").reshape(nv, 3)
        face = np.frombuffer(f.read(13 * nf), dtype=np.dtype([("n", "u1"), ("i", "<i4", 3)]))
    if nv and len(v) != nv or len(face) != nf or (nf and (face["n"] != 3).any()):
        raise ValueError(f"{path}: truncated or not a triangle mesh")
    return v, face["i"].astype(np.int64)


def triangle_areas(v, tri):
    return 0.5 * np.linalg.norm(np.cross(v[tri[:, 1]] - v[tri[:, 0]],
                                         v[tri[:, 2]] - v[tri[:, 0]]), axis=1)


def log_area_ratio(v, tri, u):
    """log10 r_t, r_t = (E_t / 4 pi) / (A_t / A) (DESIGN §6); flipped triangles count by |E_t|."""
    e, _ = plot_maps.spherical_areas(u, tri)
    a = triangle_areas(v, tri)
    r = (e / (4 * np.pi)) / np.maximum(a / a.sum(), 1e-300)
    return np.log10(np.maximum(r, 1e-300))


class Display:
    """A display copy of a mesh: the mesh itself when small, else a vertex clustering on a
    uniform grid of the surface (matplotlib has no decimation, and VTK's vtkQuadricClustering
    would pull Debian's large python3-vtk9 in for a picture; this is a few lines of numpy).
    Per-triangle values are carried by area-weighted vertex means; sphere positions by the
    normalized mean of the cluster's sphere points."""

    def __init__(self, v, tri, target=DISPLAY_TRIANGLES):
        self.full = len(tri) <= target
        self.v, self.tri = v, tri
        if self.full:
            return
        area = triangle_areas(v, tri)
        h = math.sqrt(2.0 * area.sum() / target)
        for _ in range(8):
            keys = np.floor((v - v.min(0)) / h).astype(np.int64)
            _, inv = np.unique(keys, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            g = inv[tri]
            keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 2] != g[:, 0])
            g = g[keep]
            _, first = np.unique(np.sort(g, axis=1), axis=0, return_index=True)
            if len(first) <= 1.25 * target:
                break
            h *= 1.25
        self.inv, self.clusters = inv, int(inv.max()) + 1
        self.dtri = g[np.sort(first)]
        # Vertex weights: a third of the incident triangles' areas.
        self.w = np.zeros(len(v))
        for k in range(3):
            np.add.at(self.w, tri[:, k], area / 3)
        self.area = area

    def positions(self, p, unit=False):
        if self.full:
            return p
        s = np.zeros((self.clusters, 3))
        np.add.at(s, self.inv, p * self.w[:, None])
        if unit:
            return s / np.maximum(np.linalg.norm(s, axis=1), 1e-300)[:, None]
        c = np.zeros(self.clusters)
        np.add.at(c, self.inv, self.w)
        return s / np.maximum(c, 1e-300)[:, None]

    def triangles(self):
        return self.tri if self.full else self.dtri

    def vertex_values(self, per_triangle):
        """Area-weighted means of per-triangle values at the display vertices."""
        area = self.area if hasattr(self, "area") else triangle_areas(self.v, self.tri)
        vv = np.zeros(len(self.v))
        w = np.zeros(len(self.v))
        for k in range(3):
            np.add.at(vv, self.tri[:, k], per_triangle * area / 3)
            np.add.at(w, self.tri[:, k], area / 3)
        if self.full:
            return vv / np.maximum(w, 1e-300)
        s = np.zeros(self.clusters)
        c = np.zeros(self.clusters)
        np.add.at(s, self.inv, vv)
        np.add.at(c, self.inv, w)
        return s / np.maximum(c, 1e-300)

    def values(self, per_triangle):
        if self.full:
            return per_triangle
        return self.vertex_values(per_triangle)[self.dtri].mean(axis=1)


def view_vector(elev, azim):
    e, a = math.radians(elev), math.radians(azim)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])


def draw_mesh(ax, v, tri, facecolors, elev, azim, limits):
    """Shaded triangles seen from (elev, azim); faces turned away are culled (closed,
    outward-oriented meshes), which also spares mplot3d's painter's sort most of its errors."""
    n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    d = view_vector(elev, azim)
    front = n @ d > 0
    # A light near the viewer (a little above, a little right): every visible face is lit,
    # faces of different orientations stay apart.
    light = view_vector(elev + 10, azim + 20)
    shade = 0.35 + 0.65 * np.clip(n[front] @ light, 0, 1)
    fc = np.asarray(facecolors)
    fc = fc[front] if fc.ndim == 2 else np.tile(fc, (int(front.sum()), 1))
    fc = fc.copy()
    fc[:, :3] *= shade[:, None]
    coll = Poly3DCollection(v[tri[front]], facecolors=fc, edgecolors="none", linewidths=0,
                            antialiased=False)
    ax.add_collection3d(coll)
    c, r = limits
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1), zoom=ZOOM)
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()


def principal_frame(v):
    """Centre c and rotation R (rows: display x, y, z) with the principal axes of the vertices:
    the longest along x, the second along z (up), the shortest along y (towards the viewer)."""
    c = v.mean(0)
    w, e = np.linalg.eigh(np.cov((v - c).T))
    e = e[:, np.argsort(w)[::-1]]
    r = np.stack([e[:, 0], e[:, 2], e[:, 1]])
    if np.linalg.det(r) < 0:
        r[1] = -r[1]
    return c, r


def limits_of(v):
    """Centre and half-size of the view box (in the principal frame): the largest half extent."""
    lo, hi = v.min(0), v.max(0)
    return (lo + hi) / 2, 0.55 * float((hi - lo).max())


def save(fig, path):
    fig.savefig(path, dpi=DPI)  # no bbox_inches: the size stays exactly figsize × DPI
    plt.close(fig)


def picture_surface_sphere(path, disp, v, u, values, norm, title):
    fig = plt.figure(figsize=SIZE_SURFACE_SPHERE)
    cmap = plt.get_cmap(CMAP)
    fcol = cmap(norm(disp.values(values)))
    tri = disp.triangles()
    dv = disp.positions(v)
    du = disp.positions(u, unit=True)
    panels = [(dv, ELEV, AZIM, "surface, coloured by r_t"),
              (dv, -ELEV, AZIM + 180, "surface, opposite side"),
              (du, ELEV, AZIM, "sphere map, as the surface"),
              (du, -ELEV, AZIM + 180, "sphere map, opposite side")]
    surface_limits = limits_of(dv)
    for k, (p, elev, azim, name) in enumerate(panels):
        ax = fig.add_axes([0.005 + k * 0.228, 0.02, 0.228, 0.86], projection="3d")
        draw_mesh(ax, p, tri, fcol, elev, azim,
                  surface_limits if k < 2 else (np.zeros(3), 1.0))
        ax.set_title(name, fontsize=10)
    cax = fig.add_axes([0.935, 0.12, 0.012, 0.7])
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), cax=cax,
                 label="log₁₀ r_t (area ratio)")
    fig.suptitle(title + ("" if disp.full else
                          f"  [display: {len(tri)} of {len(values)} triangles]"), fontsize=11)
    save(fig, path)


def picture_phi_theta(path, tri, u, title):
    theta = np.arccos(np.clip(u[:, 2], -1, 1))
    phi = np.mod(np.arctan2(u[:, 1], u[:, 0]), 2 * np.pi)
    fig, ax = plt.subplots(figsize=SIZE_PHI_THETA)
    plot_maps.draw_map(ax, tri, theta, phi, linewidth=0.15 if len(tri) > 20000 else 0.3)
    ax.set_title(title)
    fig.tight_layout()
    save(fig, path)


def picture_areas(path, curves, title):
    fig, ax = plt.subplots(figsize=SIZE_AREAS)
    for label, rel, flips in curves:
        x = np.linspace(0, 1, len(rel))
        ax.plot(x, np.log10(np.maximum(rel, 1e-300)),
                label=f"{label}: min {rel[0]:.1e}, max {rel[-1]:.1e}, {flips} flips")
    ax.axhline(0, color="0.6", linewidth=0.8)
    ax.set_xlabel("triangles, sorted by spherical area (fraction)")
    ax.set_ylabel("log₁₀ (E_t / (4π/F))")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, path)


def picture_reconstructions(path, disp, v, recons, title):
    fig = plt.figure(figsize=SIZE_RECONSTRUCTIONS)
    lim = limits_of(v)
    panels = [("original surface", disp.positions(v), disp.triangles(), lim)]
    for d, rv, rt in recons:
        # mplot3d does not clip at the axes: a reconstruction far outside the surface (a fit
        # on a clustered map) gets its own scale, and the title says so.
        own = limits_of(rv)
        scale = max(own[1], float(np.abs(rv - lim[0]).max())) / lim[1]
        if scale > 1.5:
            panels.append((f"degree {d} (drawn at 1/{scale:.0f} scale)", rv, rt, own))
        else:
            panels.append((f"degree {d}", rv, rt, lim))
    width = 0.98 / max(len(panels), 1)
    for k, (name, p, tri, box) in enumerate(panels):
        ax = fig.add_axes([0.01 + k * width, 0.02, width, 0.86], projection="3d")
        draw_mesh(ax, p, tri, colors.to_rgba("#8fb4d9"), ELEV, AZIM, box)
        ax.set_title(name, fontsize=10, color="C3" if box is not lim else "k")
    fig.suptitle(title, fontsize=11)
    save(fig, path)


def tradeoff_degree(rows):
    """The degree of the trade-off pictures: 20 if an object has it, else the highest error
    degree present (None without reconstruction errors)."""
    degrees = {int(k.rsplit("L", 1)[1]) for r in rows for k in r
               if k.startswith("reconstruction_rms_voxels_L") and finite(r[k])}
    if not degrees:
        return None
    return 20 if 20 in degrees else max(degrees)


def finite(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def tradeoff_point(row, degree):
    """(D_A, vertex RMS, held-back RMS) of a row in voxels; held-back None when absent."""
    x = row.get("area_distortion")
    y = row.get(f"reconstruction_rms_voxels_L{degree}")
    h = row.get(f"heldback_rms_voxels_L{degree}")
    if not (finite(x) and finite(y)):
        return None
    return x, y, h if finite(h) else None


def tradeoff_axes(ax, degree, xs, ys):
    if xs and plot_maps_wide(xs):
        ax.set_xscale("log")
    if ys and plot_maps_wide(ys):
        ax.set_yscale("log")
    ax.set_xlabel("D_A (area distortion)")
    ax.set_ylabel(f"fit RMS at degree {degree} (voxels)")
    ax.grid(True, alpha=0.3)


def plot_maps_wide(values):
    """True if positive values span more than two decades (then the axis is logarithmic)."""
    pos = [v for v in values if v > 0]
    return len(pos) == len(values) and bool(pos) and max(pos) / min(pos) > 100


def picture_tradeoff_store(path, rows, degree, title):
    """D_A against the fit RMS for the done objects of the store: filled dots at the vertices
    (the fitted points), open circles at the held-back triangle centroids, joined per object."""
    pts = [p for p in (tradeoff_point(r, degree) for r in rows if r.get("status") == "done") if p]
    fig, ax = plt.subplots(figsize=SIZE_TRADEOFF)
    xs = [p[0] for p in pts]
    ys = [p[1] for p in pts] + [p[2] for p in pts if p[2] is not None]
    for x, y, h in pts:
        if h is not None:
            ax.plot([x, x], [y, h], color="0.7", linewidth=0.8, zorder=1)
    ax.scatter(xs, [p[1] for p in pts], s=22, color="C0", zorder=3,
               label=f"at the vertices ({len(pts)} objects)")
    held = [(p[0], p[2]) for p in pts if p[2] is not None]
    if held:
        ax.scatter([h[0] for h in held], [h[1] for h in held], s=30, facecolors="none",
                   edgecolors="C3", zorder=2, label="at the held-back triangle centroids")
    tradeoff_axes(ax, degree, xs, ys)
    ax.set_title(title)
    ax.legend(fontsize="small")
    fig.tight_layout()
    save(fig, path)


def picture_tradeoff_object(path, row, rows, degree, others, title):
    """One object's trade-off: its stored map and the other maps of it (`others`: [(label,
    figures row)], e.g. the harmonic map and the compared stores' maps), the store's other
    objects in grey behind."""
    fig, ax = plt.subplots(figsize=SIZE_TRADEOFF)
    xs, ys = [], []
    back = [p for p in (tradeoff_point(r, degree) for r in rows
                        if r.get("status") == "done" and r.get("id") != row.get("id")) if p]
    if back:
        ax.scatter([p[0] for p in back], [p[1] for p in back], s=10, color="0.8", zorder=1,
                   label=f"the store's other objects ({len(back)})")
        xs += [p[0] for p in back]
        ys += [p[1] for p in back]
    maps = [("stored map", row)] + others
    for k, (name, figures) in enumerate(maps):
        p = tradeoff_point(figures, degree)
        if not p:
            continue
        x, y, h = p
        colour = f"C{k % 10}"
        # Markers and sizes differ by map, so that a compared store's equal map still shows.
        marker, size = MARKERS[k % len(MARKERS)], max(20, 90 - 20 * k)
        ax.scatter([x], [y], s=size, color=colour, marker=marker, zorder=3 + k,
                   label=f"{name}: D_A {x:.3g}, RMS {y:.3g}"
                   + (f", held-back {h:.3g}" if h is not None else ""))
        xs.append(x)
        ys.append(y)
        if h is not None:
            ax.plot([x, x], [y, h], color=colour, linewidth=1.0, zorder=2)
            ax.scatter([x], [h], s=size, facecolors="none", edgecolors=colour, marker=marker,
                       zorder=3 + k)
            ys.append(h)
    tradeoff_axes(ax, degree, xs, ys)
    ax.set_title(title)
    ax.legend(fontsize="small", title="filled: at the vertices; open: held-back centroids",
              title_fontsize="small")
    fig.tight_layout()
    save(fig, path)


def b64(array, dtype):
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def write_view3d(path, key, disp, v, u, values, norm, recon):
    """The 3D view's data as a classic script (file:// pages cannot fetch): base64 typed arrays
    of the display surface and sphere map (same triangles, per-vertex colours of log10 r_t) and
    of the reconstruction."""
    rgb = (plt.get_cmap(CMAP)(norm(disp.vertex_values(values)))[:, :3] * 255).round()
    data = {"surface": b64(disp.positions(v), "<f4"), "sphere": b64(disp.positions(u, True), "<f4"),
            "triangles": b64(disp.triangles(), "<u4"), "colours": b64(rgb, "u1")}
    if recon:
        degree, rv, rt = recon
        data.update({"recon_degree": int(degree), "recon": b64(rv, "<f4"),
                     "recon_triangles": b64(rt, "<u4")})
    with open(path, "w", encoding="ascii") as f:
        f.write("window.VOXSPHERE_3D = window.VOXSPHERE_3D || {};\n")
        f.write(f"window.VOXSPHERE_3D[{json.dumps(key)}] = {json.dumps(data)};\n")


# ---- the page --------------------------------------------------------------------------------

def fmt(v, spec=".3g"):
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return format(v, spec) if math.isfinite(v) else "–"
    return str(v)


def columns(rows):
    """(header, key, format) of the table; reconstruction errors for every degree present."""
    degrees = sorted({int(k.rsplit("L", 1)[1]) for r in rows for k in r
                      if k.startswith("reconstruction_rms_voxels_L")})
    cols = [("id", "id", None), ("method", "method", None), ("status", "status", None),
            ("reason", "reason", None), ("vertices", "vertices", None),
            ("flips", "flips", None), ("initial flips", "initial_flips", None),
            ("D_A", "area_distortion", ".4f"), ("initial D_A", "initial_area_distortion", ".4f"),
            ("min r", "area_ratio_min", ".2e"), ("max r", "area_ratio_max", ".3g"),
            ("D_L", "length_distortion", ".4f"), ("L2 stretch", "stretch_l2", ".4f"),
            ("SH degree", "sh_degree", None)]
    cols += [(f"RMS L{d} (vox)", f"reconstruction_rms_voxels_L{d}", ".3f") for d in degrees]
    cols += [(f"held-back L{d} (vox)", f"heldback_rms_voxels_L{d}", ".3f") for d in degrees[-1:]]
    cols += [(f"max L{d} (vox)", f"reconstruction_max_voxels_L{d}", ".3f") for d in degrees[-1:]]
    cols += [(f"vol. err L{d}", f"volume_rel_error_L{d}", "+.4f") for d in degrees[-1:]]
    cols += [("optimize s", "optimize_seconds", ".2f"), ("total s", "seconds", ".2f")]
    return cols


SORT_JS = """
document.querySelectorAll('table.sortable th').forEach(function (th, col) {
  th.addEventListener('click', function () {
    var table = th.closest('table'), body = table.tBodies[0];
    var asc = th.getAttribute('data-dir') !== 'asc';
    table.querySelectorAll('th').forEach(function (h) { h.removeAttribute('data-dir'); });
    th.setAttribute('data-dir', asc ? 'asc' : 'desc');
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = a.cells[col].getAttribute('data-v'), y = b.cells[col].getAttribute('data-v');
      var nx = parseFloat(x), ny = parseFloat(y), r;
      if (!isNaN(nx) && !isNaN(ny)) r = nx - ny;
      else if (isNaN(nx) !== isNaN(ny)) r = isNaN(nx) ? 1 : -1;
      else r = x < y ? -1 : x > y ? 1 : 0;
      return asc ? r : -r;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
"""

VIEW3D_JS = """
function v3dArray(s, T) {
  var bin = atob(s), bytes = new Uint8Array(bin.length);
  for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new T(bytes.buffer);
}
function v3dMesh(positions, triangles, colours, material) {
  var g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  if (colours) g.setAttribute('color', new THREE.BufferAttribute(colours, 3, true));
  g.setIndex(new THREE.BufferAttribute(triangles, 1));
  g.computeBoundingSphere();
  var s = g.boundingSphere;
  g.translate(-s.center.x, -s.center.y, -s.center.z);
  g.scale(1 / s.radius, 1 / s.radius, 1 / s.radius);
  g.computeVertexNormals();
  return new THREE.Mesh(g, material);
}
function v3dBuild(box, d) {
  var w = Math.min(box.parentNode.clientWidth || 1200, 1200), h = Math.round(w / 3);
  var renderer = new THREE.WebGLRenderer({antialias: true});
  renderer.setSize(w, h);
  renderer.setClearColor(0xffffff);
  var scene = new THREE.Scene(), camera = new THREE.PerspectiveCamera(30, w / h, 0.1, 100);
  camera.position.set(0, 0, 7.5);
  scene.add(new THREE.AmbientLight(0xffffff, 0.45));
  var light = new THREE.DirectionalLight(0xffffff, 0.65);
  light.position.set(1, 1, 2);
  scene.add(light);
  var tri = v3dArray(d.triangles, Uint32Array), col = v3dArray(d.colours, Uint8Array);
  var coloured = new THREE.MeshLambertMaterial({vertexColors: true, side: THREE.DoubleSide});
  var meshes = [v3dMesh(v3dArray(d.surface, Float32Array), tri, col, coloured),
                v3dMesh(v3dArray(d.sphere, Float32Array), tri, col, coloured)];
  if (d.recon) meshes.push(v3dMesh(v3dArray(d.recon, Float32Array),
      v3dArray(d.recon_triangles, Uint32Array), null,
      new THREE.MeshLambertMaterial({color: 0x8fb4d9, side: THREE.DoubleSide})));
  // The principal frame of the pictures: z (the second axis) up, tilted a little towards the
  // viewer.
  meshes.forEach(function (m, i) {
    m.position.x = (i - 1) * 2.3;
    m.rotation.x = -Math.PI / 2 + 0.4;
    scene.add(m);
  });
  var draw = function () { renderer.render(scene, camera); };
  var el = renderer.domElement, last = null;
  el.addEventListener('pointerdown', function (ev) { last = [ev.clientX, ev.clientY]; });
  window.addEventListener('pointerup', function () { last = null; });
  el.addEventListener('pointermove', function (ev) {
    if (!last) return;
    var dx = ev.clientX - last[0], dy = ev.clientY - last[1];
    last = [ev.clientX, ev.clientY];
    meshes.forEach(function (m) { m.rotation.y += dx * 0.01; m.rotation.x += dy * 0.01; });
    draw();
  });
  el.addEventListener('wheel', function (ev) {
    ev.preventDefault();
    camera.position.z = Math.min(30, Math.max(2, camera.position.z * (ev.deltaY > 0 ? 1.1 : 0.9)));
    draw();
  }, {passive: false});
  box.innerHTML = '';
  box.appendChild(el);
  var caption = document.createElement('p');
  caption.className = 'note';
  caption.textContent = 'surface · sphere map (colour: log10 r_t, as above)' +
      (d.recon ? ' · reconstruction, degree ' + d.recon_degree : '');
  box.appendChild(caption);
  draw();
}
document.querySelectorAll('div.v3d button').forEach(function (button) {
  button.addEventListener('click', function () {
    var box = button.parentNode, key = button.getAttribute('data-key');
    var probe = document.createElement('canvas');
    if (typeof THREE === 'undefined' || !(probe.getContext('webgl2') || probe.getContext('webgl'))) {
      box.textContent = 'This browser has no WebGL: no 3D view.';
      return;
    }
    var done = function () { v3dBuild(box, window.VOXSPHERE_3D[key]); };
    if (window.VOXSPHERE_3D && window.VOXSPHERE_3D[key]) { done(); return; }
    var script = document.createElement('script');
    script.src = button.getAttribute('data-src');
    script.onload = done;
    script.onerror = function () { box.textContent = script.src + ' is missing.'; };
    document.body.appendChild(script);
  });
});
"""

CSS = """
body { font-family: sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; font-size: 12px; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; }
td.t { text-align: left; max-width: 28em; }
th { background: #eee; cursor: pointer; user-select: none; }
th[data-dir=asc]::after { content: " ▲"; } th[data-dir=desc]::after { content: " ▼"; }
tr.failed td { background: #fdecec; }
img { display: block; margin: 0.5em 0; max-width: 100%; height: auto; }
section { border-top: 2px solid #ddd; margin-top: 2em; }
.note { color: #666; font-size: 13px; }
"""


def comparison_section(comparison, out_dir):
    """The comparison of several stores (`voxsphere compare`'s table and pictures, drawn by
    compare.py into out_dir/compare/) as HTML lines."""
    with open(os.path.join(out_dir, comparison["json"]), encoding="utf-8") as fh:
        data = json.load(fh)
    with open(os.path.join(out_dir, comparison["pictures"]), encoding="utf-8") as fh:
        pics = json.load(fh)
    folder = os.path.dirname(comparison["json"])
    for p in pics:
        p["file"] = f"{folder}/{p['file']}"
    return ["<section id=\"comparison\"><h2>comparison of the stores</h2>",
            f"<p class=\"note\">{len(data['stores'])} stores, baseline "
            f"{html.escape(data['baseline'])}; median, p90 and max over each store's done "
            "objects; wins, losses and ties per object against the baseline (as voxsphere "
            "compare prints them; the tables as TSV in compare/).</p>",
            compare.table_html(data), compare.pictures_html(pics), "</section>"]


def page(manifest, objects, out_dir):
    rows = [o["row"] for o in objects]
    cols = columns(rows)
    e = html.escape
    h = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
         "<link rel=\"icon\" href=\"data:,\">",
         f"<title>voxsphere report: {e(os.path.basename(manifest['store']))}</title>",
         f"<style>{CSS}</style></head><body>",
         f"<h1>voxsphere report: {e(manifest['store'])}</h1>",
         f"<p class=\"note\">{len(rows)} objects; store written by voxsphere "
         f"{e(manifest['software_version'])} at {e(manifest['store_created'])}; report made "
         f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}. r_t = (E_t/4π)/(A_t/A) is the "
         "area ratio of triangle t (DESIGN §6); click a column to sort.</p>",
         "<table class=\"sortable\"><thead><tr>"]
    h += [f"<th>{e(name)}</th>" for name, _, _ in cols]
    h.append("</tr></thead><tbody>")
    for o in objects:
        r = o["row"]
        cls = "" if r.get("status") == "done" else " class=\"failed\""
        h.append(f"<tr{cls}>")
        for name, key, spec in cols:
            v = r.get(key)
            text = fmt(v, spec) if spec else fmt(v)
            sv = "" if v is None else (str(v) if not isinstance(v, float) or math.isfinite(v)
                                       else "")
            if key == "id":
                text = f"<a href=\"#{e(o['prefix'])}\">{e(text)}</a>"
            else:
                text = e(text)
            tcls = " class=\"t\"" if spec is None and key in ("id", "method", "status",
                                                              "reason") else ""
            tip = (f" title=\"{e(r['method_reason'])}\"" if key == "method" and
                   r.get("method_reason") else "")
            h.append(f"<td{tcls}{tip} data-v=\"{e(sv)}\">{text}</td>")
        h.append("</tr>")
    h.append("</tbody></table>")
    if manifest.get("tradeoff_picture"):
        pic = manifest["tradeoff_picture"]
        w, hh = pic["size"]
        h.append(f"<h3>{e(pic['title'])}</h3>")
        h.append(f"<img src=\"{e(pic['file'])}\" width=\"{w}\" height=\"{hh}\" "
                 f"alt=\"{e(pic['title'])}\">")
    if manifest.get("comparison"):
        h += comparison_section(manifest["comparison"], out_dir)
    for o in objects:
        r = o["row"]
        h.append(f"<section id=\"{e(o['prefix'])}\"><h2>{e(r['id'])}</h2>")
        why = f" ({e(r['method_reason'])})" if r.get("method_reason") else ""
        h.append(f"<p class=\"note\">{e(r.get('source', ''))} · label {r.get('label')} · "
                 f"method {e(str(r.get('method')))}{why} · {r.get('vertices')} vertices, "
                 f"{r.get('triangles')} triangles</p>")
        if r.get("status") != "done":
            h.append(f"<p>failed in stage {e(str(r.get('failed_stage')))}: "
                     f"{e(str(r.get('reason')))}</p></section>")
            continue
        if o.get("harmonic_map_error"):
            h.append(f"<p class=\"note\">harmonic map not drawn: "
                     f"{e(o['harmonic_map_error'])}</p>")
        if o.get("view3d"):
            h.append("<h3>interactive 3D view: surface, stored sphere map and the highest "
                     "reconstruction (drag to turn, wheel to zoom)</h3>")
            h.append(f"<div class=\"v3d\" id=\"v3d-{e(o['prefix'])}\"><button type=\"button\" "
                     f"data-key=\"{e(o['prefix'])}\" data-src=\"{e(o['view3d'])}\">"
                     "show the 3D view</button></div>")
        for pic in o["pictures"]:
            w, hh = pic["size"]
            h.append(f"<h3>{e(pic['title'])}</h3>")
            h.append(f"<img src=\"{e(pic['file'])}\" width=\"{w}\" height=\"{hh}\" "
                     f"alt=\"{e(pic['title'])}\">")
        h.append("</section>")
    if manifest.get("three_js"):
        h.append(f"<script src=\"{e(manifest['three_js'])}\"></script>")
        h.append(f"<script>{VIEW3D_JS}</script>")
    h.append(f"<script>{SORT_JS}</script></body></html>")
    with open(os.path.join(out_dir, "index.html"), "w", encoding="utf-8") as f:
        f.write("\n".join(h) + "\n")


def pixels(size):
    return [int(round(size[0] * DPI)), int(round(size[1] * DPI))]


def compared_maps(manifest, out_dir):
    """[(store name, {metric: {id: value}})] of the stores compared with this one (the
    comparison's first store is this one), from compare/compare.json; [] without them."""
    comparison = manifest.get("comparison")
    if not comparison:
        return []
    with open(os.path.join(out_dir, comparison["json"]), encoding="utf-8") as fh:
        stores = json.load(fh)["stores"]
    return [(s["name"], s.get("values", {})) for s in stores[1:]]


def object_tradeoff(o, context, out_dir):
    """The object's trade-off picture ({file, title, size}), or None without error degrees."""
    r = o["row"]
    degree = context["degree"]
    if degree is None or not tradeoff_point(r, degree):
        return None
    others = []
    if o.get("harmonic_figures"):
        others.append(("harmonic map (recomputed, same fit)", o["harmonic_figures"]))
    for name, values in context["compared"]:
        figures = {k: values.get(k, {}).get(r["id"])
                   for k in ("area_distortion", f"reconstruction_rms_voxels_L{degree}",
                             f"heldback_rms_voxels_L{degree}")}
        others.append((f"store {name}", figures))
    file = f"img/{o['prefix']}.tradeoff.png"
    picture_tradeoff_object(os.path.join(out_dir, file), r, context["rows"], degree, others,
                            f"{r['id']}: area distortion against the degree-{degree} fit error")
    return {"file": file, "title": f"trade-off: D_A against the degree-{degree} fit RMS "
            "(vertices and held-back centroids)", "size": pixels(SIZE_TRADEOFF)}


def object_pictures(f, o, out_dir, context):
    """Draws one done object's pictures; returns [{file, title, size}]."""
    r = o["row"]
    a = plot_maps.object_arrays(f, o["index"])
    v, tri = a["vertices"], a["triangles"].astype(np.int64)
    p = o["prefix"]
    maps = []
    if o.get("harmonic_map"):
        u0, t0 = read_ply(os.path.join(out_dir, o["harmonic_map"]))
        if len(u0) != len(v) or len(t0) != len(tri):
            raise ValueError(f"{o['harmonic_map']}: not the surface's vertices and triangles")
        maps.append(("harmonic", "harmonic initial map (recomputed)", u0))
    final = r.get("method", "")
    if r.get("optimized"):
        final += " + optimizer"
    maps.append(("final", f"stored map ({final})", a["sphere"]))
    values = [log_area_ratio(v, tri, u) for _, _, u in maps]
    # Display coordinates: the principal frame of the surface (the sphere maps turned alike;
    # a rotation changes no area).
    centre, rot = principal_frame(v)
    v = (v - centre) @ rot.T
    maps = [(name, label, u @ rot.T) for name, label, u in maps]
    # One colour scale for all maps of the object: ±the largest |log10 r| seen, within [0.5, 6].
    m = max(float(np.max(np.abs(x))) for x in values)
    m = min(max(m, 0.5), 6.0)
    norm = colors.Normalize(vmin=-m, vmax=m, clip=True)
    disp = Display(v, tri)
    pics = []
    curves = []
    for (name, label, u), val in zip(maps, values):
        file = f"img/{p}.{name}.surface_sphere.png"
        picture_surface_sphere(os.path.join(out_dir, file), disp, v, u, val, norm,
                               f"{r['id']}: {label}")
        pics.append({"file": file, "title": f"{label}: surface and sphere, area ratio",
                     "size": pixels(SIZE_SURFACE_SPHERE)})
        file = f"img/{p}.{name}.phi_theta.png"
        picture_phi_theta(os.path.join(out_dir, file), tri, u,
                          f"{r['id']}: {label} in the (φ, θ) plane")
        pics.append({"file": file, "title": f"{label}: (φ, θ) plane",
                     "size": pixels(SIZE_PHI_THETA)})
        rel, flips = plot_maps.sorted_relative_areas(u, tri)
        curves.append((label, rel, flips))
    file = f"img/{p}.areas.png"
    picture_areas(os.path.join(out_dir, file), curves,
                  f"{r['id']}: sorted spherical triangle areas")
    pics.append({"file": file, "title": "sorted spherical triangle areas (log₁₀)",
                 "size": pixels(SIZE_AREAS)})
    if o["reconstructions"]:
        recons = []
        for rec in o["reconstructions"]:
            rv, rt = read_ply(os.path.join(out_dir, rec["file"]))
            recons.append((rec["degree"], (rv - centre) @ rot.T, rt))
        file = f"img/{p}.reconstructions.png"
        picture_reconstructions(os.path.join(out_dir, file), disp, v, recons,
                                f"{r['id']}: SH reconstructions (icosphere level "
                                f"{o.get('icosphere_level', '')})".replace(" level )", ")"))
        pics.append({"file": file, "title": "original surface and SH reconstructions",
                     "size": pixels(SIZE_RECONSTRUCTIONS)})
    tradeoff = object_tradeoff(o, context, out_dir)
    if tradeoff:
        pics.append(tradeoff)
    if o.get("three_js"):
        file = f"img/{p}.view3d.js"
        write_view3d(os.path.join(out_dir, file), p, disp, v, maps[-1][2], values[-1], norm,
                     recons[-1] if o["reconstructions"] else None)
        o["view3d"] = file
    return pics


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: report.py DIR/report.json")
    manifest_path = sys.argv[1]
    out_dir = os.path.dirname(os.path.abspath(manifest_path))
    with open(manifest_path, encoding="utf-8") as fh:
        manifest = json.load(fh)
    os.makedirs(os.path.join(out_dir, "img"), exist_ok=True)
    objects = manifest["objects"]
    rows = [o["row"] for o in objects]
    context = {"rows": rows, "degree": tradeoff_degree(rows),
               "compared": compared_maps(manifest, out_dir)}
    if context["degree"] is not None:
        d = context["degree"]
        file = "img/tradeoff.png"
        picture_tradeoff_store(os.path.join(out_dir, file), rows, d,
                               f"area distortion against the degree-{d} fit error, "
                               f"{len(rows)} objects")
        manifest["tradeoff_picture"] = {
            "file": file, "size": pixels(SIZE_TRADEOFF),
            "title": f"trade-off of the store's objects: D_A against the degree-{d} fit RMS at "
                     "the vertices and at the held-back triangle centroids"}
    with h5py.File(manifest["store"], "r") as f:
        for o in objects:
            o["pictures"] = []
            o["icosphere_level"] = manifest.get("icosphere_level")
            o["three_js"] = manifest.get("three_js")
            if o["row"].get("status") != "done":
                continue
            try:
                o["pictures"] = object_pictures(f, o, out_dir, context)
            except Exception as ex:  # one object's pictures must not lose the whole report
                print(f"report.py: object '{o['row']['id']}': {ex}", file=sys.stderr)
                o["harmonic_map_error"] = f"pictures failed: {ex}"
                o["pictures_failed"] = True
    page(manifest, objects, out_dir)
    failed = [o["row"]["id"] for o in objects if o.get("pictures_failed")]
    if failed:
        print(f"report.py: the pictures of {len(failed)} objects failed: {', '.join(failed)}",
              file=sys.stderr)
        sys.exit(3)


if __name__ == "__main__":
    main()
