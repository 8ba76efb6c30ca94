#!/usr/bin/python3
"""Seed corpus for the libFuzzer targets (fuzz/): small valid images in each format the image
reader target picks by its first byte, and small masks (ball, torus, hollow cube, two blobs,
random) in the byte layout of fuzz/mask_decode.h.  Usage: make_fuzz_corpus.py OUT_DIR"""
import gzip
import os
import random
import struct
import sys

import numpy as np

# The image target's first byte: index into fuzz/image_read_fuzz.cpp's kExt.
NII, NRRD, MHA, MGH, NII_GZ, MGZ = range(6)


def ball(n=6, r=2.2):
    c = (n - 1) / 2
    z, y, x = np.mgrid[0:n, 0:n, 0:n]
    return (((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2) <= r * r).astype(np.uint8)


def nifti(vol, datatype=2, pixdim=(1.0, 1.0, 1.0)):
    """NIfTI-1 single file: 348-byte header, 4 bytes extension flag, data (x fastest)."""
    codes = {2: (np.uint8, 8), 4: (np.int16, 16), 16: (np.float32, 32)}
    dtype, bitpix = codes[datatype]
    nz, ny, nx = vol.shape
    h = bytearray(348)
    struct.pack_into("<i", h, 0, 348)
    struct.pack_into("<8h", h, 40, 3, nx, ny, nz, 1, 1, 1, 1)
    struct.pack_into("<hh", h, 70, datatype, bitpix)
    struct.pack_into("<8f", h, 76, 1.0, *pixdim, 0, 0, 0, 0)
    struct.pack_into("<f", h, 108, 352.0)
    struct.pack_into("<f", h, 112, 1.0)  # scl_slope
    struct.pack_into("<h", h, 254, 1)    # sform_code
    struct.pack_into("<4f", h, 280, pixdim[0], 0, 0, 0)
    struct.pack_into("<4f", h, 296, 0, pixdim[1], 0, 0)
    struct.pack_into("<4f", h, 312, 0, 0, pixdim[2], 0)
    h[344:348] = b"n+1\0"
    return bytes(h) + b"\0\0\0\0" + vol.astype(dtype).tobytes()


def nrrd(vol, type_name="uint8", dtype=np.uint8, encoding="raw"):
    nz, ny, nx = vol.shape
    data = vol.astype(dtype).tobytes()
    if encoding == "gzip":
        data = gzip.compress(data)
    head = (f"NRRD0004\ntype: {type_name}\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
            f"spacings: 1 1 1\nencoding: {encoding}\nendian: little\n\n")
    return head.encode() + data


def mha(vol, compressed=False):
    nz, ny, nx = vol.shape
    data = vol.astype(np.uint8).tobytes()
    extra = ""
    if compressed:
        import zlib
        data = zlib.compress(data)
        extra = f"CompressedData = True\nCompressedDataSize = {len(data)}\n"
    head = (f"ObjectType = Image\nNDims = 3\nDimSize = {nx} {ny} {nz}\nElementSpacing = 1 1 1\n"
            f"ElementType = MET_UCHAR\n{extra}ElementDataFile = LOCAL\n")
    return head.encode() + data


def mgh(vol, mri_type=0):
    nz, ny, nx = vol.shape
    h = bytearray(284)
    struct.pack_into(">7i", h, 0, 1, nx, ny, nz, 1, mri_type, 0)
    struct.pack_into(">h", h, 28, 1)
    struct.pack_into(">3f", h, 30, 1.0, 1.0, 1.0)
    struct.pack_into(">9f", h, 42, -1, 0, 0, 0, 0, -1, 0, 1, 0)
    struct.pack_into(">3f", h, 78, 0, 0, 0)
    dtype = {0: ">u1", 1: ">i4", 3: ">f4", 4: ">i2"}[mri_type]
    return bytes(h) + vol.astype(dtype).tobytes()


def mask_bytes(vol, flags):
    """fuzz/mask_decode.h layout: flags, size−1 per axis, bits x fastest."""
    nz, ny, nx = vol.shape
    bits = np.packbits(vol.astype(np.uint8).reshape(-1), bitorder="little")
    return bytes([flags, nx - 1, ny - 1, nz - 1]) + bits.tobytes()


def main():
    out = sys.argv[1]
    images = os.path.join(out, "image_read_fuzz")
    masks = os.path.join(out, "mask_topology_fuzz")
    os.makedirs(images, exist_ok=True)
    os.makedirs(masks, exist_ok=True)
    b = ball()
    two = np.zeros((4, 5, 6), np.uint8)
    two[1:3, 1:3, 1:2] = 1
    two[1:3, 1:3, 4:6] = 2
    seeds = {
        "nii_u8": bytes([NII]) + nifti(b),
        "nii_i16": bytes([NII]) + nifti(two, 4),
        "nii_f32": bytes([NII]) + nifti(b, 16, (0.5, 1.0, 2.0)),
        "nii_gz": bytes([NII_GZ]) + gzip.compress(nifti(b)),
        "nrrd_raw": bytes([NRRD]) + nrrd(b),
        "nrrd_i16": bytes([NRRD]) + nrrd(two, "short", np.int16),
        "nrrd_float": bytes([NRRD]) + nrrd(b, "float", np.float32),
        "nrrd_gzip": bytes([NRRD]) + nrrd(b, encoding="gzip"),
        "mha_raw": bytes([MHA]) + mha(b),
        "mha_zlib": bytes([MHA]) + mha(b, compressed=True),
        "mgh_u8": bytes([MGH]) + mgh(b),
        "mgh_i32": bytes([MGH]) + mgh(two, 1),
        "mgh_f32": bytes([MGH]) + mgh(b, 3),
        "mgz": bytes([MGZ]) + gzip.compress(mgh(two, 4)),
    }
    for name, data in seeds.items():
        with open(os.path.join(images, name), "wb") as f:
            f.write(data)

    n = 10
    z, y, x = np.mgrid[0:n, 0:n, 0:n]
    c = (n - 1) / 2
    torus = ((np.hypot(x - c, y - c) - 3) ** 2 + (z - c) ** 2 <= 2.0).astype(np.uint8)
    hollow = np.zeros((n, n, n), np.uint8)
    hollow[1:9, 1:9, 1:9] = 1
    hollow[4:6, 4:6, 4:6] = 0
    blobs = np.zeros((n, n, n), np.uint8)
    blobs[1:4, 1:4, 1:4] = 1
    blobs[5:9, 5:9, 5:9] = 1
    diagonal = np.zeros((3, 3, 3), np.uint8)
    diagonal[0, 0, 0] = diagonal[1, 1, 0] = diagonal[1, 1, 1] = 1
    rng = random.Random(11)
    shapes = {"ball": ball(8, 3), "torus": torus, "hollow": hollow, "blobs": blobs,
              "diagonal": diagonal, "voxel": np.ones((1, 1, 1), np.uint8)}
    for k in range(4):
        shapes[f"random{k}"] = (np.array([rng.random() for _ in range(6 * 7 * 8)])
                                .reshape(6, 7, 8) < 0.3 + 0.15 * k).astype(np.uint8)
    for name, vol in shapes.items():
        for flags in (0x00, 0x01, 0x06, 0x07, 0x02 | 0x10, 0x04 | 0x08):
            with open(os.path.join(masks, f"{name}_{flags:02x}"), "wb") as f:
                f.write(mask_bytes(vol, flags))


if __name__ == "__main__":
    main()
