#!/usr/bin/python3
"""Writes the small hand-made sample log data/logs/sample/ (format_version 1).

A fixed base sweeps the rod between -0.6 and 0.6 rad at 77 Hz (jittered stamps);
a flat obstacle stops it beyond theta = 0.35 rad, so the rod bends there with
Gamma = c * psi. The frames carry a constant sensor bias and datasheet-level
noise, quantised like the real frame. Deterministic (seed 7). The simulator
(`feeler simulate`) writes richer logs with ground truth; this one only gives
`feeler decode` something real to read.
"""
import os
import sys

import numpy as np

C = np.array([
    [-0.1, 0, 0, 3.1, 0.2, -3.4],
    [0, -3.7, -0.2, 1.8, 0, 0],
    [5.667, 0, 6, 0, 6, 0],
    [0, 0, 0.073, 0, -0.0758, 0],
    [-0.080, 0, 0.0436, 0, 0.0436, 0],
    [0, -0.04367, 0, -0.0436, 0.0022, -0.043],
])
EI = 1.15e11 * 7.85e-13
L = 0.491
c = 3 * EI / L


def frame(volts, ticks1, ticks2, reset=0):
    fields = [int(round((np.clip(v, -10.24, 10.24) + 25) * 1e4)) for v in volts]
    return "".join(f"{f:06d}" for f in fields) + f"{ticks1 + 1000:04d}{ticks2 + 1000:04d}{reset}"


def main(out_dir):
    rng = np.random.default_rng(7)
    os.makedirs(out_dir, exist_ok=True)
    n = 770  # 10 s
    dt = rng.normal(1 / 77, 0.0015, n).clip(0.008, 0.02)
    t = np.cumsum(dt)
    t0 = 1_700_000_000_000_000_000
    stamps = (t0 + t * 1e9).astype(np.int64)
    theta_ref = np.where(t < 1.5, 0.0, 0.6 * np.sin(2 * np.pi * 0.2 * (t - 1.5)))
    psi = -np.clip(theta_ref - 0.35, 0, None)  # obstacle on the +theta side
    gamma = c * psi
    bias = np.array([0.02, -0.01, 0.05, 0.001, -0.002, 0.003])
    noise = np.array([0.005, 0.005, 0.01, 0.001, 0.001, 0.001])
    Cinv = np.linalg.inv(C)
    with open(os.path.join(out_dir, "haptic.csv"), "w") as f:
        f.write("stamp_ns,data\n")
        for k in range(n):
            w = bias + rng.normal(0, 1, 6) * noise
            w[5] += gamma[k]
            w[1] += gamma[k] / L  # lateral tip force F = Gamma / L
            volts = Cinv @ w
            ticks = 2048 + int(round((theta_ref[k] + psi[k] * 0) * 4096 / (2 * np.pi)))
            f.write(f"{stamps[k]},{frame(volts, ticks, 2048)}\n")
    with open(os.path.join(out_dir, "motor_cmd.csv"), "w") as f:
        f.write("stamp_ns,ticks1,ticks2\n")
        for k in range(0, n, 4):
            f.write(f"{stamps[k]},{2048 + int(round(theta_ref[k] * 4096 / (2 * np.pi)))},2048\n")
    with open(os.path.join(out_dir, "log.yaml"), "w") as f:
        f.write("format_version: 1\nsetup: bench\nmedium: air\n"
                "config: bluerov2_antenna.yaml\n"
                "description: hand-made sample, fixed base sweeping against a flat stop "
                "beyond theta = 0.35 rad (scripts/make_sample_log.py)\n")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "data/logs/sample")
