#!/usr/bin/python3
"""Python/numpy decoders of the same frames as bench/decode_bench.cc, for the
side-by-side figure. Two versions:
  plain:      a per-frame Python loop (int() on the fields, numpy for C @ v),
              as a script written around the ROS callback would do it;
  vectorised: the whole batch at once with numpy array arithmetic.
Prints frames/s (median of 5 runs) as JSON.
"""
import json
import statistics
import time

import numpy as np

C = np.array([
    [-0.1, 0, 0, 3.1, 0.2, -3.4],
    [0, -3.7, -0.2, 1.8, 0, 0],
    [5.667, 0, 6, 0, 6, 0],
    [0, 0, 0.073, 0, -0.0758, 0],
    [-0.080, 0, 0.0436, 0, 0.0436, 0],
    [0, -0.04367, 0, -0.0436, 0.0022, -0.043],
])


def make_frames(n, seed=42):
    rng = np.random.default_rng(seed)
    v = rng.uniform(-5, 5, (n, 6))
    t = rng.integers(0, 4096, (n, 2))
    f = np.rint((v + 25) * 1e4).astype(np.int64)
    return ["".join(f"{x:06d}" for x in f[i]) + f"{t[i,0]+1000:04d}{t[i,1]+1000:04d}0"
            for i in range(n)]


def decode_plain(frames, bias_n=50):
    out = []
    for s in frames:
        if len(s) != 45 or not s.isdigit():
            continue
        volts = np.array([int(s[6 * c:6 * c + 6]) / 1e4 - 25 for c in range(6)])
        w = C @ volts
        th1 = (int(s[36:40]) - 1000 - 2048) * 2 * np.pi / 4096
        th2 = (int(s[40:44]) - 1000 - 2048) * 2 * np.pi / 4096
        out.append((w, th1, th2))
    bias = np.mean([o[0] for o in out[:bias_n]], axis=0)
    return [(w - bias, a, b) for w, a, b in out]


def decode_vectorised(frames, bias_n=50):
    b = np.frombuffer("".join(frames).encode(), dtype=np.uint8).reshape(-1, 45)
    d = (b - 48).astype(np.int64)
    ok = (d[:, :44] <= 9).all(axis=1) & (d[:, :44] >= 0).all(axis=1)
    d = d[ok]
    p6 = 10 ** np.arange(5, -1, -1)
    p4 = 10 ** np.arange(3, -1, -1)
    ch = d[:, :36].reshape(-1, 6, 6) @ p6
    volts = ch / 1e4 - 25
    w = volts @ C.T
    w -= w[:bias_n].mean(axis=0)
    th1 = ((d[:, 36:40] @ p4) - 1000 - 2048) * 2 * np.pi / 4096
    th2 = ((d[:, 40:44] @ p4) - 1000 - 2048) * 2 * np.pi / 4096
    return w, th1, th2


def rate(fn, frames, runs=5):
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn(frames)
        times.append(time.perf_counter() - t0)
    return len(frames) / statistics.median(times)


if __name__ == "__main__":
    frames = make_frames(1 << 16)
    print(json.dumps({
        "frames": len(frames),
        "plain_frames_per_s": rate(decode_plain, frames, 3),
        "vectorised_frames_per_s": rate(decode_vectorised, frames),
    }, indent=2))
