#!/usr/bin/python3
"""Generates data/walls/rough_quay_wall.ply: a rough masonry quay-wall patch.

The patch is vertical, 3 m wide (y in [-1.5, 1.5]) and 2 m tall (z in [-2, 0]),
its mean surface in the plane x = 0, facing -x (the water is at x < 0, the solid
at x > 0). The face is a height field x = f(y, z): blocks of 0.40 m x 0.25 m in
running bond, each set back or proud by a random few millimetres, with recessed
mortar joints, plus a gentle small-scale roughness. Triangles are wound
counter-clockwise seen from the water (outward normal ~ -x), as feeler expects.

Deterministic (fixed seed); writes binary little-endian PLY with double
vertices. Usage: /usr/bin/python3 scripts/make_wall_mesh.py [output.ply]
"""
import os
import struct
import sys

import numpy as np

SEED = 20240611
WIDTH_M, HEIGHT_M = 3.0, 2.0
NY, NZ = 100, 51                 # grid vertices: 2 (NY-1)(NZ-1) = 9900 triangles
BLOCK_W, BLOCK_H = 0.40, 0.25    # masonry block size
JOINT_M = 0.012                  # mortar joint depth (set back into the wall)
JOINT_HALF_WIDTH = 0.015
BLOCK_RELIEF_M = 0.008           # std of a block's offset
ROUGH_M = 0.003                  # small-scale roughness amplitude


def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def height_field(y, z, rng):
    """x offset of the face (m, > 0 into the wall) at (y, z) in W."""
    rows = int(np.ceil(HEIGHT_M / BLOCK_H)) + 2
    cols = int(np.ceil(WIDTH_M / BLOCK_W)) + 3
    offsets = rng.normal(0.0, BLOCK_RELIEF_M, size=(rows, cols))
    tilt = rng.normal(0.0, 0.01, size=(rows, cols, 2))  # slight block tilt (rad)
    v = (z + HEIGHT_M) / BLOCK_H                         # block row coordinate
    row = np.floor(v).astype(int)
    u = (y + WIDTH_M / 2) / BLOCK_W + 0.5 * (row % 2)    # running bond
    col = np.floor(u).astype(int) + 1
    fu, fv = u - np.floor(u), v - np.floor(v)
    # Distance to the nearest joint, in metres.
    dj = np.minimum(np.minimum(fu, 1 - fu) * BLOCK_W, np.minimum(fv, 1 - fv) * BLOCK_H)
    joint = JOINT_M * (1 - smoothstep(dj / JOINT_HALF_WIDTH))
    r, c = np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)
    block = -offsets[r, c] + tilt[r, c, 0] * (fu - 0.5) * BLOCK_W \
        + tilt[r, c, 1] * (fv - 0.5) * BLOCK_H
    block *= smoothstep(dj / JOINT_HALF_WIDTH)
    rough = np.zeros_like(y)
    for _ in range(6):
        ky, kz = rng.uniform(8, 40, size=2)
        ph = rng.uniform(0, 2 * np.pi)
        rough += np.sin(ky * y + kz * z + ph)
    rough *= ROUGH_M / np.sqrt(6)
    return block + joint + rough


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "..", "data", "walls",
        "rough_quay_wall.ply")
    rng = np.random.RandomState(SEED)
    ys = np.linspace(-WIDTH_M / 2, WIDTH_M / 2, NY)
    zs = np.linspace(-HEIGHT_M, 0.0, NZ)
    Y, Z = np.meshgrid(ys, zs, indexing="ij")            # (NY, NZ)
    X = height_field(Y, Z, rng)
    verts = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    idx = np.arange(NY * NZ).reshape(NY, NZ)
    a, b = idx[:-1, :-1], idx[1:, :-1]                   # (i, j), (i+1, j)
    c, d = idx[1:, 1:], idx[:-1, 1:]                     # (i+1, j+1), (i, j+1)
    # (A, D, C), (A, C, B): normal along -x, into the water.
    tris = np.concatenate([np.stack([a, d, c], -1).reshape(-1, 3),
                           np.stack([a, c, b], -1).reshape(-1, 3)])
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment feeler rough quay wall, scripts/make_wall_mesh.py seed %d\n"
        "comment frame W (m), z up, face at x ~ 0 facing -x\n"
        "element vertex %d\nproperty double x\nproperty double y\nproperty double z\n"
        "element face %d\nproperty list uchar int vertex_indices\nend_header\n"
        % (SEED, len(verts), len(tris)))
    with open(out, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(verts.astype("<f8").tobytes())
        face = np.zeros(len(tris), dtype=[("n", "u1"), ("i", "<i4", 3)])
        face["n"] = 3
        face["i"] = tris
        f.write(face.tobytes())
    print("%s: %d vertices, %d triangles, x in [%.4f, %.4f] m"
          % (out, len(verts), len(tris), X.min(), X.max()))


if __name__ == "__main__":
    main()
