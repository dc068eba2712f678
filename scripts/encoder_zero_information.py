#!/usr/bin/env python3
"""What a simulated log on a plane wall tells about the encoder zero.

The encoder zero δθ turns the chord about the motor axis: a tip at lever l
(the chord's reach along the wall, signed: tip minus axis along the wall's
tangent) moves along the wall normal by −δθ·l (out of the wall n = −x: the chord
turned counter-clockwise by the zero read too large). A wall patch takes an offset
and a tilt along its extent (offset + slope · s, s the position along the
wall), so a tap k on patch p contributes, along the normal,

    e_k = d_p + a_p s_k − δθ l_k + noise_k

This script takes a reconstruction of the log (contacts.csv, summary.json's
patches) and the log's truth/ (poses, the plane x = wall), groups the
contacts by tap, gives every tap its mean position s_k along the wall, its
lever l_k (from the true pose: the motor axis at p_B + R (h, 0, 0)) and its
mean error e_k along the normal, assigns it to the nearest patch, and prints:

  - the Fisher information of δθ, Σ_p Σ_k (l_k − l̂_k)² / σ², with l̂_k the
    lever predicted from (1, s_k) on its patch (what the patch cannot absorb),
    and σ_δθ = σ / sqrt(Σ residual lever²) for the per-tap scatter σ;
  - the least-squares δθ from the taps themselves (the model above), and σ
    of the tap errors after the fit (the per-tap noise, shared within a tap:
    pose error, rod model error).

Usage: encoder_zero_information.py LOG RECONSTRUCTION [--joint-offset 0.3]
       [--sigma-mm S]   (a per-tap σ to use in place of the fitted one)
The wall must be the plane x = x_w with normal −x (the calib_* scenarios).
"""
import argparse
import csv
import json
import math
import os

import numpy as np


def read_csv(path):
    with open(path) as f:
        r = csv.DictReader(f)
        return [row for row in r]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("log")
    ap.add_argument("recon")
    ap.add_argument("--joint-offset", type=float, default=0.3)
    ap.add_argument("--wall-x", type=float, default=1.0)
    ap.add_argument("--sigma-mm", type=float, default=None)
    ap.add_argument("--per-tap", action="store_true")
    a = ap.parse_args()

    pose = np.array(
        [[float(v) for v in (r["stamp_ns"], r["x"], r["y"], r["qz"], r["qw"])]
         for r in read_csv(os.path.join(a.log, "truth", "pose.csv"))])
    yaw = 2 * np.arctan2(pose[:, 3], pose[:, 4])
    contacts = read_csv(os.path.join(a.recon, "contacts.csv"))
    patches = json.load(open(os.path.join(a.recon, "summary.json")))["estimator"]["patches"]
    centroids = np.array([p["centroid_m"] for p in patches])

    taps = {}
    for c in contacts:
        t = int(c["tap"])
        if t < 0:
            continue
        taps.setdefault(t, []).append((float(c["stamp_ns"]), float(c["x"]), float(c["y"]),
                                       float(c["z"])))
    rows = []  # (patch, s, lever, error, n)
    for t, cs in sorted(taps.items()):
        cs = np.array(cs)
        stamp = np.median(cs[:, 0])
        i = min(np.searchsorted(pose[:, 0], stamp), len(pose) - 1)
        axis_y = pose[i, 2] + a.joint_offset * math.sin(yaw[i])
        s = cs[:, 2].mean()
        z = cs[:, 3].mean()
        lever = s - axis_y
        err = cs[:, 1].mean() - a.wall_x
        d = np.hypot(centroids[:, 1] - s, centroids[:, 2] - z)
        rows.append((int(np.argmin(d)), s, lever, err, len(cs), yaw[i]))
    rows = np.array(rows)

    # The per-patch regressors: offset and slope of every patch, δθ last.
    ids = sorted(set(rows[:, 0].astype(int)))
    cols = 2 * len(ids) + 1
    A = np.zeros((len(rows), cols))
    for k, r in enumerate(rows):
        j = ids.index(int(r[0]))
        A[k, 2 * j] = 1.0
        A[k, 2 * j + 1] = r[1]
        A[k, -1] = -r[2]
    # Drop the columns that the ones before them determine (a one-tap
    # patch's slope).
    _, rr = np.linalg.qr(A)
    good = [c for c in range(cols - 1) if abs(rr[c, c]) > 1e-9] + [cols - 1]
    A = A[:, good]
    x, _, rank, _ = np.linalg.lstsq(A, rows[:, 3], rcond=None)
    dof = len(rows) - rank
    resid = rows[:, 3] - A @ x
    sigma_fit = math.sqrt(resid @ resid / max(dof, 1))
    sigma = a.sigma_mm * 1e-3 if a.sigma_mm else sigma_fit
    cov = np.linalg.inv(A.T @ A) * sigma ** 2
    # The lever's part the patches cannot absorb.
    B = A[:, :-1]
    lev = A[:, -1]
    lev_res = lev - B @ np.linalg.lstsq(B, lev, rcond=None)[0]
    if a.per_tap:
        for k, r in enumerate(rows):
            print("tap patch %2d s %+.3f lever %+.3f yaw %+.3f err %+.3f mm resid %+.3f "
                  "n %d" % (r[0], r[1], r[2], r[5], r[3] * 1e3, resid[k] * 1e3, r[4]))
    print("taps %d patches %d dof %d; lever RMS %.3f m, not absorbed %.3f m RMS"
          % (len(rows), len(ids), dof, math.sqrt(np.mean(lev ** 2)),
             math.sqrt(np.mean(lev_res ** 2))))
    print("tap scatter σ %.3f mm (fit); δθ %.3f ± %.3f mrad (σ %.3f mm per tap)"
          % (sigma_fit * 1e3, x[-1] * 1e3, math.sqrt(cov[-1, -1]) * 1e3, sigma * 1e3))


if __name__ == "__main__":
    main()
