#!/usr/bin/env python3
"""What the mocap-free mode can know: a linear covariance analysis along a simulated log's truth.

A Kalman filter over the planar error state of `reconstruct --poses free` run on the true
trajectory of LOG (truth/pose.csv) with the system config's IMU noise: yaw, the gyro's z bias,
the tilt about x and y with their gyro biases (a tilt makes g·δθ of horizontal acceleration: with
the ROV level, only a measured horizontal position tells it from an acceleration), the horizontal
position and velocity and the accelerometer's horizontal bias. Measurements: the motion capture
for the first S seconds (1 mm, 2 mrad at 100 Hz), then each contact of CONTACTS
(contacts_body.csv of `reconstruct --poses free`: the contact in B, its normal) as a distance
from its wall, n·δp + ℓ·δφ with ℓ = n·(z × R p_BC) the tip's lever about z, σ SIGMA_C; the
window's Gauss-Markov velocity prior (σ 0.1 m/s, τ 10 s) between steps. Walls: x = const
(normal ±x) and y = const (normal ±y), told apart by the contact's normal turned by the true yaw.
Prints σ of yaw, x, y and vx each PERIOD seconds, and the largest x and y σ since the previous
line (between the taps of a wall its coordinate's σ grows with the tilt's drift). No depth state (the yaw and the horizontal
position do not depend on it). Needs numpy.

  /usr/bin/python3 scripts/mocap_free_covariance.py LOG CONTACTS [--mocap-start=S]
      [--sigma-c=M] [--no-gm] [--no-accel] [--constant-lever] [--period=S]

--no-accel drops the trajectory's accelerations (the turnarounds' yaw information);
--constant-lever gives every contact pool_wall_long's mean lever (the chord's spread's).
"""
import math
import sys

import numpy as np


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    opts = dict(a[2:].split("=", 1) if "=" in a else (a[2:], "1") for a in argv if a.startswith("--"))
    if len(args) != 2:
        print(__doc__)
        return 2
    log, contacts_csv = args
    mocap_end = float(opts.get("mocap-start", 20.0))
    sig_c = float(opts.get("sigma-c", 5e-4))
    period = float(opts.get("period", 60.0))
    gm = "no-gm" not in opts

    pose = np.genfromtxt(log + "/truth/pose.csv", delimiter=",", names=True)
    t0 = pose["stamp_ns"][0]
    t = (pose["stamp_ns"] - t0) * 1e-9
    yaw = np.unwrap(2 * np.arctan2(pose["qz"], pose["qw"]))
    dt = 0.05
    steps = int(t[-1] / dt)
    tt = np.arange(steps) * dt
    x = np.interp(tt, t, pose["x"])
    y = np.interp(tt, t, pose["y"])
    psi = np.interp(tt, t, yaw)
    ax = np.gradient(np.gradient(x, dt), dt)
    ay = np.gradient(np.gradient(y, dt), dt)
    if "no-accel" in opts:
        ax[:] = 0
        ay[:] = 0
    c = np.genfromtxt(contacts_csv, delimiter=",", names=True)
    tc = (c["t_ns"] - t0) * 1e-9

    # data/config/bluerov2_antenna.yaml: gyro 0.002 rad/s and accel 0.02 m/s² per 100 Hz
    # sample, bias walks 1e-5 rad/s/√s and 1e-4 m/s²/√s.
    qg, qa, qbg, qba, g = 0.002**2 * 0.01, 0.02**2 * 0.01, 1e-5**2, 1e-4**2, 9.81
    # 0 φ, 1 b_gz, 2 θx, 3 θy, 4 b_gx, 5 b_gy, 6 px, 7 py, 8 vx, 9 vy, 10 b_ax, 11 b_ay
    n = 12
    P = np.diag([1e-4, 1e-6, 1e-4, 1e-4, 1e-6, 1e-6, 1e-4, 1e-4, 1e-2, 1e-2, 1e-2, 1e-2])
    a_gm = math.exp(-dt / 10.0)
    s_gm = 0.1 * math.sqrt(1 - a_gm**2)
    ci = 0

    def update(P, H, var):
        S = H @ P @ H + var
        K = P @ H / S
        return P - np.outer(K, H @ P)

    print("t_s yaw_std_deg x_std_mm y_std_mm vx_std_mm_s x_std_max_mm y_std_max_mm")
    var_max = np.zeros(2)
    for k in range(steps):
        F = np.eye(n)
        F[0, 1] = -dt
        F[2, 4] = -dt
        F[3, 5] = -dt
        F[6, 8] = dt
        F[7, 9] = dt
        F[8, 0] = -ay[k] * dt  # d(R a)/dφ
        F[9, 0] = ax[k] * dt
        F[8, 3] = g * dt  # tilt: g·δθ
        F[9, 2] = -g * dt
        F[8, 10] = -dt
        F[9, 11] = -dt
        Q = np.zeros((n, n))
        for i in (0, 2, 3):
            Q[i, i] = qg * dt
        for i in (1, 4, 5):
            Q[i, i] = qbg * dt
        Q[8, 8] = Q[9, 9] = qa * dt
        Q[10, 10] = Q[11, 11] = qba * dt
        if gm:
            # (x_i, x_j) jointly, the factor v_j − a v_i ~ N(0, s²), then x_i marginalized.
            Pj = np.block([[P, P @ F.T], [F @ P, F @ P @ F.T + Q]])
            for i in (8, 9):
                H = np.zeros(2 * n)
                H[n + i] = 1
                H[i] = -a_gm
                Pj = update(Pj, H, s_gm**2)
            P = Pj[n:, n:]
        else:
            P = F @ P @ F.T + Q
        tk = tt[k]
        if tk < mocap_end:
            for i, s in ((6, 1e-3), (7, 1e-3), (0, 2e-3), (2, 2e-3), (3, 2e-3)):
                H = np.zeros(n)
                H[i] = 1
                P = update(P, H, s**2 / (dt * 100))
        while ci < len(tc) and tc[ci] < tk + dt:
            if tc[ci] >= tk and tk >= mocap_end:
                cs, sn = math.cos(psi[k]), math.sin(psi[k])
                if "constant-lever" in opts:
                    rb = np.array([0.5617, -0.4193])
                else:
                    rb = np.array([c["x"][ci], c["y"][ci]])
                rw = np.array([cs * rb[0] - sn * rb[1], sn * rb[0] + cs * rb[1]])
                nb = np.array([c["nx"][ci], c["ny"][ci]])
                nw = np.array([cs * nb[0] - sn * nb[1], sn * nb[0] + cs * nb[1]])
                nw = np.array([np.sign(nw[0]), 0.0]) if abs(nw[0]) > abs(nw[1]) else np.array([0.0, np.sign(nw[1])])
                H = np.zeros(n)
                H[6], H[7] = nw
                H[0] = nw @ np.array([-rw[1], rw[0]])
                P = update(P, H, sig_c**2)
            ci += 1
        var_max = np.maximum(var_max, [P[6, 6], P[7, 7]])
        if k % int(round(period / dt)) == 0 or k == steps - 1:
            print("%.0f %.3f %.2f %.2f %.2f %.2f %.2f" % (tk, math.degrees(math.sqrt(P[0, 0])), 1e3 * math.sqrt(P[6, 6]),
                                                          1e3 * math.sqrt(P[7, 7]), 1e3 * math.sqrt(P[8, 8]),
                                                          1e3 * math.sqrt(var_max[0]), 1e3 * math.sqrt(var_max[1])))
            var_max[:] = 0
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
