#!/usr/bin/env python3
"""Independent checker of `voxsphere export` output (no voxsphere code): reads the surface and
sphere meshes of one object (PLY binary/ASCII or OBJ) and checks that they have the same vertex
count and the same triangles, that sphere vertices are unit vectors, and that the sphere map is
orientation-preserving (reports flips). Exit 0 if consistent, 1 otherwise.

usage: check_export.py SURFACE SPHERE [--max-flips N]
"""
import math
import struct
import sys


def read_ply(path):
    with open(path, "rb") as f:
        header = []
        while True:
            line = f.readline().decode("ascii").strip()
            header.append(line)
            if line == "end_header":
                break
        fmt = next(l.split()[1] for l in header if l.startswith("format"))
        nv = nf = 0
        vprops = []
        face_types = None
        current = None
        for l in header:
            p = l.split()
            if p[0] == "element":
                current = p[1]
                if current == "vertex":
                    nv = int(p[2])
                elif current == "face":
                    nf = int(p[2])
            elif p[0] == "property" and current == "vertex":
                vprops.append(p[1])
            elif p[0] == "property" and current == "face" and p[1] == "list":
                face_types = (p[2], p[3])
        sizes = {"char": "b", "uchar": "B", "int8": "b", "uint8": "B", "short": "h",
                 "ushort": "H", "int": "i", "int32": "i", "uint": "I", "uint32": "I",
                 "float": "f", "float32": "f", "double": "d", "float64": "d"}
        verts, faces = [], []
        if fmt == "ascii":
            for _ in range(nv):
                verts.append(tuple(float(x) for x in f.readline().split()[:3]))
            for _ in range(nf):
                p = f.readline().split()
                faces.append(tuple(int(x) for x in p[1:1 + int(p[0])]))
        else:
            end = "<" if fmt == "binary_little_endian" else ">"
            vfmt = end + "".join(sizes[t] for t in vprops)
            vsize = struct.calcsize(vfmt)
            for _ in range(nv):
                verts.append(struct.unpack(vfmt, f.read(vsize))[:3])
            cfmt, ifmt = end + sizes[face_types[0]], sizes[face_types[1]]
            for _ in range(nf):
                (n,) = struct.unpack(cfmt, f.read(struct.calcsize(cfmt)))
                ffmt = end + ifmt * n
                faces.append(struct.unpack(ffmt, f.read(struct.calcsize(ffmt))))
        return verts, faces


def read_obj(path):
    verts, faces = [], []
    with open(path) as f:
        for line in f:
            p = line.split()
            if not p:
                continue
            if p[0] == "v":
                verts.append(tuple(float(x) for x in p[1:4]))
            elif p[0] == "f":
                faces.append(tuple(int(x.split("/")[0]) - 1 for x in p[1:]))
    return verts, faces


def read_mesh(path):
    return read_ply(path) if path.endswith(".ply") else read_obj(path)


def main():
    args = sys.argv[1:]
    max_flips = None
    if "--max-flips" in args:
        i = args.index("--max-flips")
        max_flips = int(args[i + 1])
        del args[i:i + 2]
    if len(args) != 2:
        print(__doc__)
        return 2
    sv, sf = read_mesh(args[0])
    pv, pf = read_mesh(args[1])
    ok = True
    if len(sv) != len(pv):
        print(f"vertex counts differ: {len(sv)} vs {len(pv)}")
        ok = False
    if sf != pf:
        print(f"triangles differ ({len(sf)} vs {len(pf)})")
        ok = False
    worst = max(abs(math.sqrt(x * x + y * y + z * z) - 1.0) for x, y, z in pv)
    if worst > 1e-9:
        print(f"sphere vertices are not unit vectors (max |1-|u|| = {worst:.3g})")
        ok = False
    flips = 0
    for a, b, c in pf:
        ua, ub, uc = pv[a], pv[b], pv[c]
        det = (ua[0] * (ub[1] * uc[2] - ub[2] * uc[1]) - ua[1] * (ub[0] * uc[2] - ub[2] * uc[0])
               + ua[2] * (ub[0] * uc[1] - ub[1] * uc[0]))
        if det <= 0:
            flips += 1
    if max_flips is not None and flips > max_flips:
        print(f"{flips} flipped triangles (allowed {max_flips})")
        ok = False
    print(f"{'OK' if ok else 'MISMATCH'}: {len(sv)} vertices, {len(sf)} triangles, "
          f"{flips} flips")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
