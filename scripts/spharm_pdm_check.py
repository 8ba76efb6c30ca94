#!/usr/bin/python3
"""Checks one object's SPHARM-PDM file set (voxsphere export --format spharm-pdm) on its own.

    /usr/bin/python3 scripts/spharm_pdm_check.py DIR ID [--subdiv N] [--tolerance T]

Reads every VTK file with VTK (python3-vtk9) and evaluates the .coef files with an
implementation of SPHARM-PDM's basis written here from its formulas (numpy only):

    x(θ, φ) = Σ_l [ c[l²] N_l0 P_l(cos θ)
                   + Σ_{m=1..l} N_lm P_l^m(cos θ) (c[l²+2m−1] cos mφ + c[l²+2m] sin mφ) ],
    N_lm = √((2l+1)/(4π) · (l−m)!/(l+m)!),  P_l^m with the Condon–Shortley phase,

at the parameter points of SPHARM-PDM's mesh source: for vertex v of its subdivided icosahedron
(rebuilt here in its vertex order), φ = atan2(v_y, v_x) + π, θ = atan(v_z/√(v_x²+v_y²)) + π/2.
Passes when those evaluations equal the points of _SPHARM.vtk and _SPHARM_ellalign.vtk to the
relative tolerance, when they carry SPHARM-PDM's point arrays _paraPhi, _paraPhiHalf, _paraTheta
and _paraMix (the angles above), when _surf.vtk and _para.vtk have the same point count and
triangles, when
the ellipsoid-aligned coefficients have SPHARM-PDM's canonical degree 1 (degree 0 zero, the
coefficients 2, 3, 1 along +x, +y, +z) and when the ellipsoid-aligned mesh is a rotation of the
other. Prints one JSON line of figures; exit code 1 with the reason on stderr otherwise.
"""
import argparse
import json
import math
import re
import sys

import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy


def read_vtk(path, arrays=()):
    reader = vtk.vtkPolyDataReader()
    reader.SetFileName(path)
    reader.ReadAllFieldsOn()
    reader.Update()
    data = reader.GetOutput()
    if reader.GetErrorCode() != 0 or data.GetNumberOfPoints() == 0:
        raise ValueError(f"{path}: VTK cannot read it as PolyData")
    points = vtk_to_numpy(data.GetPoints().GetData()).astype(float)
    cells = []
    for i in range(data.GetNumberOfCells()):
        cell = data.GetCell(i)
        if cell.GetNumberOfPoints() != 3:
            raise ValueError(f"{path}: cell {i} is not a triangle")
        cells.append([cell.GetPointId(k) for k in range(3)])
    if not arrays:
        return points, np.array(cells, dtype=np.int64)
    values = {}
    for name in arrays:
        a = data.GetPointData().GetArray(name)
        values[name] = None if a is None else vtk_to_numpy(a).astype(float)
    return points, np.array(cells, dtype=np.int64), values


def read_coef(path):
    """The {count, {x, y, z}, ...} text as a count×3 array."""
    with open(path) as f:
        text = f.read()
    numbers = re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", text)
    count = int(numbers[0])
    values = np.array([float(v) for v in numbers[1:]])
    if values.size != 3 * count:
        raise ValueError(f"{path}: {values.size} values for {count} coefficients")
    root = math.isqrt(count)
    if root * root != count:
        raise ValueError(f"{path}: {count} coefficients is not (N+1)^2")
    return values.reshape(count, 3)


def legendre_cs(l, m, x):
    """P_l^m(x) with the Condon–Shortley phase, by the recurrence in l from P_m^m."""
    pmm = np.ones_like(x)
    somx2 = np.sqrt((1.0 - x) * (1.0 + x))
    for i in range(1, m + 1):
        pmm = pmm * (-(2 * i - 1)) * somx2
    if l == m:
        return pmm
    pmm1 = x * (2 * m + 1) * pmm
    for ll in range(m + 2, l + 1):
        pmm, pmm1 = pmm1, (x * (2 * ll - 1) * pmm1 - (ll + m - 1) * pmm) / (ll - m)
    return pmm1


def evaluate(coef, phi, theta):
    """SPHARM-PDM's expansion (count×3 coefficients) at the angles (arrays): #P×3."""
    degree = math.isqrt(coef.shape[0]) - 1
    x = np.cos(theta)
    out = np.zeros((phi.size, 3))
    for l in range(degree + 1):
        for m in range(l + 1):
            quotient = math.prod(range(l - m + 1, l + m + 1))  # (l+m)!/(l−m)!
            n = math.sqrt((2 * l + 1) / (4 * math.pi) / quotient)
            p = n * legendre_cs(l, m, x)
            if m == 0:
                out += np.outer(p, coef[l * l])
            else:
                out += np.outer(p * np.cos(m * phi), coef[l * l + 2 * m - 1])
                out += np.outer(p * np.sin(m * phi), coef[l * l + 2 * m])
    return out


def icosahedron(n):
    """SPHARM-PDM's subdivided icosahedron's vertices, in its order."""
    X, Z = 0.525731112119133606, 0.850650808352039932
    corners = np.array([[-X, 0, Z], [X, 0, Z], [-X, 0, -Z], [X, 0, -Z], [0, Z, X], [0, Z, -X],
                        [0, -Z, X], [0, -Z, -X], [Z, X, 0], [-Z, X, 0], [Z, -X, 0], [-Z, -X, 0]])
    faces = [(0, 4, 1), (0, 9, 4), (9, 5, 4), (4, 5, 8), (4, 8, 1), (8, 10, 1), (8, 3, 10),
             (5, 3, 8), (5, 2, 3), (2, 7, 3), (7, 10, 3), (7, 6, 10), (7, 11, 6), (11, 0, 6),
             (0, 1, 6), (6, 1, 10), (9, 0, 11), (9, 11, 2), (9, 2, 5), (7, 2, 11)]
    edges = sorted({tuple(sorted((f[i], f[(i + 1) % 3]))) for f in faces for i in range(3)})
    points = [c for c in corners]
    for a, b in edges:
        for s in range(1, n):
            points.append(corners[a] + s * (corners[b] - corners[a]) / n)
    for a, b, c in faces:
        for i in range(2, n):
            for j in range(1, i):
                points.append(corners[a] + i * (corners[b] - corners[a]) / n
                              + j * (corners[c] - corners[b]) / n)
    points = np.array(points)
    return points / np.linalg.norm(points, axis=1, keepdims=True)


def relative_error(a, b):
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir")
    parser.add_argument("id")
    parser.add_argument("--subdiv", type=int, default=10)
    parser.add_argument("--tolerance", type=float, default=1e-9)
    args = parser.parse_args()
    base = f"{args.dir}/{args.id}"
    n = args.subdiv
    failures = []
    figures = {}

    surf, surf_cells = read_vtk(base + "_surf.vtk")
    para, para_cells = read_vtk(base + "_para.vtk")
    figures["surface_points"] = len(surf)
    if len(surf) != len(para) or not np.array_equal(surf_cells, para_cells):
        failures.append("_surf.vtk and _para.vtk differ in points count or triangles")
    figures["para_radius_deviation"] = float(np.abs(np.linalg.norm(para, axis=1) - 1).max())
    if figures["para_radius_deviation"] > 1e-12:
        failures.append("_para.vtk points are not unit vectors")

    v = icosahedron(n)
    phi = np.arctan2(v[:, 1], v[:, 0]) + math.pi
    with np.errstate(divide="ignore"):  # a vertex on the z axis: atan(±inf) = ±π/2
        theta = np.arctan(v[:, 2] / np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2)) + math.pi / 2
    half = np.where(phi > math.pi, 2 * math.pi - phi, phi)
    expected_arrays = {"_paraPhi": phi, "_paraPhiHalf": half, "_paraTheta": theta,
                       "_paraMix": theta / math.pi * (half / math.pi + 1)}
    meshes = {}
    for name in ("SPHARM", "SPHARM_ellalign"):
        coef = read_coef(f"{base}_{name}.coef")
        points, cells, arrays = read_vtk(f"{base}_{name}.vtk", expected_arrays)
        for array, expected in expected_arrays.items():
            got = arrays[array]
            if got is None or got.shape != expected.shape or \
                    not np.allclose(got, expected, rtol=0, atol=1e-12):
                failures.append(f"_{name}.vtk: point array {array} missing or not SPHARM-PDM's")
        if len(points) != 10 * n * n + 2 or len(cells) != 20 * n * n:
            failures.append(f"_{name}.vtk has {len(points)} points and {len(cells)} triangles, "
                            f"not {10 * n * n + 2} and {20 * n * n}")
            continue
        err = relative_error(evaluate(coef, phi, theta), points)
        figures[f"{name}_relative_error"] = err
        if not err <= args.tolerance:
            failures.append(f"_{name}.coef evaluated at SPHARM-PDM's points differs from "
                            f"_{name}.vtk by {err:.3g} relative")
        meshes[name] = (coef, points)
        figures["degree"] = math.isqrt(coef.shape[0]) - 1

    if len(meshes) == 2:
        coef, aligned = meshes["SPHARM_ellalign"]
        scale = np.abs(coef[1:4]).max()
        off_axis = max(abs(coef[0]).max(), abs(coef[2][1:]).max(), abs(coef[3][[0, 2]]).max(),
                       abs(coef[1][:2]).max()) / scale
        figures["ellalign_off_axis"] = float(off_axis)
        if not off_axis <= args.tolerance or min(coef[2][0], coef[3][1], coef[1][2]) <= 0:
            failures.append("_SPHARM_ellalign.coef is not in the ellipsoid frame "
                            "(degree 0 zero, coefficients 2, 3, 1 along +x, +y, +z)")
        # aligned = E (original − t): a proper rotation (Kabsch) with nothing left over.
        original = meshes["SPHARM"][1]
        a = original - original.mean(axis=0)
        b = aligned - aligned.mean(axis=0)
        u, _, vt = np.linalg.svd(b.T @ a)
        e = u @ vt
        figures["ellalign_det"] = float(np.linalg.det(e))
        err = relative_error(a @ e.T, b)
        figures["ellalign_rigid_error"] = err
        if figures["ellalign_det"] < 0 or not err <= args.tolerance * 100:
            failures.append(f"_SPHARM_ellalign.vtk is not a rotation of _SPHARM.vtk "
                            f"({err:.3g} relative)")

    print(json.dumps(figures))
    for f in failures:
        print(f"{base}: {f}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (OSError, ValueError) as e:
        print(f"spharm_pdm_check: {e}", file=sys.stderr)
        sys.exit(1)
