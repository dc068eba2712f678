#!/usr/bin/python3
"""Compares feeler_node's published contacts (phase A) with `feeler
reconstruct` on the same bag, and checks the diagnostics of phase B (a lost and
restarted haptic publisher, a replay that sends time back). Exit 1 on a failed
check."""
import json
import sys

import numpy as np

offline_csv, online_csv, checker_json, latency_csv = sys.argv[1:5]
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


def load(path):
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return a if a.size else np.zeros((0, 12))


off = load(offline_csv)
on_all = load(online_csv)
c = json.load(open(checker_json))
counts, diag = c["counts"], c["diagnostics"]
# Phase A: the first play of the bag, up to the test's mark.
on = on_all[: counts.get("phase_a_contacts", len(on_all))]
print(f"offline contacts {len(off)}, online contacts (phase A) {len(on)}")
# Match by stamp: the node stamps a frame with its arrival on the ROS clock
# (rosbag play's /clock at 1 kHz), smoothed over the frame rate; that is
# within a few ms of the bag's record time, and frames are 13 ms apart: the
# nearest within 6 ms (under half a period) is the same frame.
tol_ns = 6_000_000
idx = np.searchsorted(on[:, 0], off[:, 0]) if len(on) else np.zeros(0, int)
d_ns = np.full(len(off), np.inf)
j_best = np.zeros(len(off), int)
for k, j in enumerate(idx):
    for jj in (j - 1, j):
        if 0 <= jj < len(on) and abs(on[jj, 0] - off[k, 0]) < d_ns[k]:
            d_ns[k] = abs(on[jj, 0] - off[k, 0])
            j_best[k] = jj
matched = d_ns <= tol_ns
err = np.linalg.norm(on[j_best[matched], 1:4] - off[matched, 1:4], axis=1) if matched.any() else np.zeros(0)
frac = matched.mean() if len(off) else 0.0
print(f"matched {matched.sum()} of {len(off)} offline contacts ({100 * frac:.1f} %)")
if len(err):
    print(f"position difference: median {1e3 * np.median(err):.3f} mm, "
          f"p95 {1e3 * np.percentile(err, 95):.3f} mm, max {1e3 * err.max():.3f} mm")
# Tolerances. The offline job adds the frames at a tap's onset and release
# that the line test recovers (the online detector needs a few frames of
# load), and smooths the pose over ±0.15 s where the node interpolates the
# newest samples: most offline contacts have an online twin, within a few
# millimetres: against the truth the online contacts are 2.6 mm median off
# (test/pipeline/online_test.cc), the offline ones 1.0 mm.
check(len(off) > 50, "the offline job found contacts (> 50)")
check(frac >= 0.75, f"≥ 75 % of the offline contacts published online ({100 * frac:.1f} %)")
check(len(err) > 0 and np.median(err) < 3e-3, "median position difference < 3 mm")
check(len(err) > 0 and np.percentile(err, 95) < 6e-3, "p95 position difference < 6 mm")
extra = len(on) - matched.sum()
check(extra <= 0.1 * max(len(on), 1), f"online contacts without an offline twin ≤ 10 % ({extra})")

lat = np.loadtxt(latency_csv, delimiter=",", skiprows=1, ndmin=2)
if lat.size:
    lat_us = lat[:, 1] / 1e3
    print(f"contact latency (haptic callback entry → contact published): median "
          f"{np.median(lat_us):.1f} µs, p99 {np.percentile(lat_us, 99):.1f} µs, "
          f"max {lat_us.max():.1f} µs over {len(lat_us)} contacts")
    check(np.percentile(lat_us, 99) <= 2000, "contact latency p99 ≤ 2 ms")

print(f"checker: {counts}")
check(counts["pose"] > 10 and counts["pose_cov_ok"] > 0, "poses with covariance published")
check(counts["map"] > 0 and counts["map_width"] > 20, "map published (latched cloud)")
check(counts["wall"] > 100, "wall estimate published")
last = diag[-1]["values"] if diag else {}
print("last diagnostics: " + ", ".join(f"{k}={v}" for k, v in sorted(last.items())
                                       if not k.endswith(".topic")))
check(any(d["message"].startswith("stale") and "haptic" in d["message"] for d in diag),
      "the lost haptic publisher reported stale")
check(int(last.get("haptic.lost", 0)) >= 1 and int(last.get("haptic.recovered", 0)) >= 1,
      "the haptic stream lost and recovered")
check(int(last.get("time_resets", 0)) >= 1, "the replay (time back) reset the online state")
check(float(last.get("solves", 0)) > 50, "window solves ran")
# ~use_window (on by default): the contacts are placed with the window's pose
# once it has one (the first keyframes come with the first IMU and motion
# capture, before the first tap).
placed = int(last.get("contacts_window_placed", 0))
check(placed > 0.9 * len(on), f"contacts placed with the window's pose ({placed})")
# With the window's pose (IMU, motion capture and contacts fused) the online
# contacts come within a millimetre of the offline window's (0.59 mm median
# measured; 2.6 mm against the truth with the raw motion capture): < 1.5 mm.
check(len(err) > 0 and np.median(err) < 1.5e-3,
      "median position difference < 1.5 mm with the window's pose")
sys.exit(1 if failures else 0)
