#!/usr/bin/env python3
"""What any contact detector could reach on a simulated log: the ceiling.

The contact's own moment. A log is simulated twice with the same scenario,
seed and settings: once as it is (LOG) and once with the wall moved out of
the rod's reach (NOWALL, `--set wall.<type>.<point>=...`). The motor angle is
the same in both (the script checks it: theta must agree to 1e-9 rad) and the
vehicle's path nearly so (the wall's push on the rod moves the vehicle by a few
millimetres; the script prints the largest difference), so per haptic frame

    Delta_i = gamma_true(LOG)_i - gamma_true(NOWALL)_i

is the moment the contact adds (truth/antenna.csv, column gamma). Before a tap
the two rods are in the same state, so at the onset Delta is exactly the
impact's moment. After a release the two rods differ by the free ringing the
wall left (no contact force): the script prints Delta's rms on the free frames
1-5 after each release, which says how dynamic the release is.

What it prints per log (RECON: a reconstruction of LOG, its frames.csv with
stamp_ns, gamma, gamma_free, contact):
  - the detection's precision and recall against the truth, and its misses and
    false alarms in each tap's onset half (the free frames back to the middle
    of the gap before it, and the tap's first half) and release half; the
    onset side's missed frames split into "sub-noise" (|Delta| < 2 sigma) and
    detectable;
  - grazing taps (at most 3 contact frames) missed whole, and false frames in
    detected taps that the truth does not flag but whose moment departs from
    the no-wall run by more than 5 sigma (a touch between two frames' stamps),
    with the precision counting those as contact;
  - the free-model error of RECON's filter on quiet free frames (at least 8
    frames from a contact): sqrt(var(gamma - gamma_free) - sigma^2);
  - the onset's bound from the loading line: Gamma = alpha + beta theta
    (SYSTEM.md sec. 6) through the tap's first frames (at most LINE_FRAMES, up
    to its largest |Delta|; noiseless truth), met with the free moment (the
    no-wall run, linear between the last free and the first contact frame).
    The Cramer-Rao variance of that angle is the line's variance there over
    the slope difference squared, sigma^2 (1/n + (theta* - mean)^2 / S_tt) /
    (beta - dGamma_free/dtheta)^2, in frames through the sweep rate and the
    frame interval; with the impact's phase within the frame interval uniform
    the expected number of frames on the wrong side is sqrt(2/pi) times that
    standard deviation. Once with sigma, once with sqrt(sigma^2 + model^2)
    (--model-std, white). Checked on the noiseless truth: the fraction of
    onsets whose line meets the free moment between the right two frames;
  - the release: the free frames after it (up to 10) whose noiseless moment
    still lies on the tap's unloading line (fitted through its frames from the largest |Delta| on)
    within 2 sigma of the line's prediction: the moment-angle relation cannot
    tell them from held frames;
  - the release's bound from the unloading line (release_bound): the line
    through the tap's last frames meets the moment of the rod with the push
    at zero at the release; the Cramer-Rao variance of that angle, with the
    slope fitted and with the rod law's -3EI/L, as expected frames on the
    wrong side per release, and the oracle that knows the moment at the true
    release and reads the last frames with the FT noise;
  - the release half's errors split: missed contact frames whose contact
    moment left (the unloading line above the release moment) is below
    2 sigma (the expected count over the release's phase), and false frames
    whose noiseless moment lies on the unloading line within 2 sigma;
  - on a plane wall, the unloading line's slope over the rod law in the motor
    angle, the absolute angle and the angle with the chord's turn from the
    joint's motion (unloading_slopes);
  - an oracle on the onset half that knows the free moment (the no-wall run):
    r = gamma_meas - gamma_true(NOWALL) with RECON's measured (noisy,
    zero-corrected) gamma; frames with |r| > 5 sigma seed an interval, which
    grows over neighbours with |r| > k sigma, intervals at most 2 frames apart
    joined; k the smallest on a 0.05 grid with precision >= 0.98.

Usage:
  detection_ceiling.py LOG NOWALL RECON [--sigma 0.001] [--model-std 0.001]
  detection_ceiling.py --table FEELER_BIN WORKDIR [--cases REGEX] [--seeds 1,2,3]
      [--model-std 0.001] [--scenarios data/scenarios] [--recon-set KEY=VALUE ...]
      simulates (cached: WORKDIR/logs/KEY, WORKDIR/nowall/KEY), reconstructs with
      FEELER_BIN into WORKDIR/out/KEY and prints one line per case and seed.
sigma is the FT's Mz noise std (N m), the log's sensors.ft.noise_std[5].
wall_follow and calib_yaw are left out: their paths answer the contacts
(wall following; calib_yaw's heading controller turns the vehicle by up to
0.1 rad differently without the wall), so the run without the wall is not
the same motion.
"""
import argparse
import math
import os
import re
import subprocess
import sys

import numpy as np

N1 = None  # the configuration's noise (1 mN m)
N2 = "sensors.ft.noise_std=[0.01,0.01,0.02,0.002,0.002,0.002]"
N04 = "sensors.ft.noise_std=[0.005,0.005,0.01,0.0004,0.0004,0.0004]"
# label, scenario, speed, zeta, noise override, Mz noise std (N m)
CASES = [
    ("shipped", "pool_wall", 0.5, 0.01, N1, 0.001),
    ("0.5,2mNm", "pool_wall", 0.5, 0.01, N2, 0.002),
    ("0.5,z0.3", "pool_wall", 0.5, 0.3, N1, 0.001),
    ("0.5,z0.7", "pool_wall", 0.5, 0.7, N1, 0.001),
    ("0.2,0.4mNm", "pool_wall", 0.2, 0.01, N04, 0.0004),
    ("0.2,0.4mNm,z0.3", "pool_wall", 0.2, 0.3, N04, 0.0004),
    ("0.2,0.4mNm,z0.7", "pool_wall", 0.2, 0.7, N04, 0.0004),
    ("0.2,2mNm", "pool_wall", 0.2, 0.01, N2, 0.002),
    ("0.2,2mNm,z0.7", "pool_wall", 0.2, 0.7, N2, 0.002),
    ("1,0.4mNm", "pool_wall", 1.0, 0.01, N04, 0.0004),
    ("1,1mNm", "pool_wall", 1.0, 0.01, N1, 0.001),
    ("1,2mNm", "pool_wall", 1.0, 0.01, N2, 0.002),
    ("1,z0.3", "pool_wall", 1.0, 0.3, N1, 0.001),
    ("1,z0.7", "pool_wall", 1.0, 0.7, N1, 0.001),
    ("corner", "corner", None, None, N1, 0.001),
    ("pillar", "pillar", None, None, N1, 0.001),
    ("corrugated", "corrugated", None, None, N1, 0.001),
    ("mesh_wall", "mesh_wall", None, None, N1, 0.001),
]
# The wall moved 5 m away from the vehicle (out of the rod's reach).
NOWALL = {
    "pool_wall": "wall.plane.point_m=[6.0,0.0,0.0]",
    "corrugated": "wall.corrugated.point_m=[6.0,0.0,0.0]",
    "mesh_wall": "wall.mesh.transform.translation_m=[6.0,0.0,0.0]",
    "pillar": "wall.cylinder.center_m=[6.2,0.0]",
    "corner": "wall.corner.vertex_m=[6.0,6.2]",
}
PREC_TARGET = 0.98
SEED_SIGMA = 5.0
JOIN_GAP = 2
# Contact frames through which the onset's loading line is drawn (at most):
# near the touch the line is straight; over a slow sweep's long loading phase
# the large deflection bends it.
LINE_FRAMES = 6
# The joint's offset forward of the centre of mass and the rod's length
# (data/config/bluerov2_antenna.yaml, SYSTEM.md sec. 3).
JOINT_OFFSET_M = 0.3
ROD_LENGTH_M = 0.491


def load(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def runs(mask):
    """[start, end) of each run of True."""
    m = np.concatenate(([False], mask.astype(bool), [False]))
    d = np.diff(m.astype(int))
    return list(zip(np.where(d == 1)[0], np.where(d == -1)[0]))


def oracle(r, sigma, truth):
    """Interval oracle on |r|/sigma; returns (precision, recall, k)."""
    z = np.abs(r) / sigma
    seeds = z > SEED_SIGMA
    n_true = truth.sum()
    best = None
    for k in np.arange(0.5, SEED_SIGMA + 1e-9, 0.05):
        above = z > k
        det = np.zeros_like(truth)
        for s, e in runs(above):
            if seeds[s:e].any():
                det[s:e] = True
        # join intervals at most JOIN_GAP frames apart
        rr = runs(det)
        for (s0, e0), (s1, e1) in zip(rr, rr[1:]):
            if s1 - e0 <= JOIN_GAP:
                det[e0:s1] = True
        tp = (det & truth).sum()
        prec = tp / max(det.sum(), 1)
        rec = tp / max(n_true, 1)
        if prec >= PREC_TARGET:
            return prec, rec, k
        if best is None or prec > best[0]:
            best = (prec, rec, k)
    return best  # no k reaches the target: the most precise


def boundary_bound(theta, g, g_free, sigma, idx, i_free, i_contact):
    """The onset angle where the contact line over idx meets the free moment
    (linear between frames i_free and i_contact): (noiseless zero between the
    two frames' angles, CRB std of the angle)."""
    th = theta[idx]
    n = len(idx)
    if n < 2 or np.ptp(th) < 1e-9:
        return None
    X = np.vstack([np.ones(n), th]).T
    a, b = np.linalg.lstsq(X, g[idx], rcond=None)[0]
    t0, t1 = theta[i_free], theta[i_contact]
    if abs(t1 - t0) < 1e-12:
        return None
    g1 = (g_free[i_contact] - g_free[i_free]) / (t1 - t0)
    g0 = g_free[i_free] - g1 * t0
    slope = b - g1
    if abs(slope) < 1e-12:
        return None
    ts = (g0 - a) / slope
    tm = th.mean()
    var = sigma ** 2 * (1.0 / n + (ts - tm) ** 2 / ((th - tm) ** 2).sum()) / slope ** 2
    lo, hi = sorted((t0, t1))
    return (1 if lo <= ts <= hi else 0), math.sqrt(var)


def release_bound(theta, g, stamps, sigma, model_std, c_rod, kmax, s, e, truth, rng,
                  draws=200):
    """The release's bound from the unloading line: Gamma = alpha + beta theta
    through the tap's last frames (at most LINE_FRAMES, from its largest
    |Delta| on; noiseless truth) meets the moment of the rod with the push at
    zero at the release, here at theta* midway between the last contact frame
    and the first free one (the release's phase within the frame interval
    uniform). The free part of the held rod's moment (drag, inertia, damping)
    hardly changes with theta over a frame, so the push's line has the
    unloading line's slope and the Cramer-Rao variance of the release angle is
    sigma^2 (1/n + (theta* - mean)^2 / S_tt) / beta^2 with the slope fitted,
    sigma^2 / (n beta^2) with the rod law's beta = -3EI/a (a = L) fixed. In
    frames through the sweep rate at the release; sqrt(2/pi) sd the expected
    number of frames on the wrong side. The oracle: a detector that knows the
    moment at the true release (the noiseless line at theta*, here drawn
    uniformly between the two frames' angles) and reads the
    last frames with noise sigma (draws of it) places the release where its
    line reaches that moment; its mean number of frames on the wrong side,
    with the fitted and with the rod law's slope (the latter off by the slope's
    model error too). Returns None for a tap of fewer than 2 frames."""
    n_all = len(g)
    idx = np.arange(max(min(kmax, e - 2), e - LINE_FRAMES), e)
    if len(idx) < 2 or e >= n_all:
        return None
    th = theta[idx]
    if np.ptp(th) < 1e-9:
        return None
    X = np.vstack([np.ones(len(idx)), th]).T
    a0, b0 = np.linalg.lstsq(X, g[idx], rcond=None)[0]
    ts = 0.5 * (theta[e - 1] + theta[e])
    g_rel = a0 + b0 * ts
    dt = stamps[e] - stamps[e - 1]
    rate = abs(theta[e] - theta[e - 1]) / dt if dt > 0 else 0.0
    if rate < 1e-6 or abs(b0) < 1e-9:
        return None
    dt_frame = np.median(np.diff(stamps))
    tm = th.mean()
    stt = ((th - tm) ** 2).sum()
    n = len(idx)
    lev = 1.0 / n + (ts - tm) ** 2 / stt
    beta_rod = -c_rod
    to_frames = math.sqrt(2 / math.pi) / rate / dt_frame
    sig_m = math.hypot(sigma, model_std)
    # Frames the oracle may misplace: the tap's last frames and the free
    # frames after it up to the next contact (at most 10).
    j1 = e
    while j1 < min(e + 10, n_all) and not truth[j1]:
        j1 += 1
    th_w = theta[idx[0]:j1]

    def wrong(t_hat):
        return np.sum((th_w - t_hat) * (th_w - ts) < 0)

    ts_mid, g_mid = ts, g_rel

    mc_fit, mc_rod = 0.0, 0.0
    for _ in range(draws):
        # the release's phase within the frame interval, uniform
        ts = theta[e - 1] + rng.uniform() * (theta[e] - theta[e - 1])
        g_rel = a0 + b0 * ts
        gn = g[idx] + sigma * rng.standard_normal(n)
        a1, b1 = np.linalg.lstsq(X, gn, rcond=None)[0]
        if abs(b1) > 1e-9:
            mc_fit += wrong((g_rel - a1) / b1)
        ar = np.mean(gn - beta_rod * th)
        mc_rod += wrong((g_rel - ar) / beta_rod)
    return dict(
        exp_fit=to_frames * sigma * math.sqrt(lev) / abs(b0),
        exp_fit_m=to_frames * sig_m * math.sqrt(lev) / abs(b0),
        exp_rod=to_frames * sigma / math.sqrt(n) / abs(beta_rod),
        mc_fit=mc_fit / draws, mc_rod=mc_rod / draws,
        beta=b0, beta_rod=beta_rod, a0=a0, ts=ts_mid, g_rel=g_mid, tap=(s, e))


def plane_normal(log):
    """The wall's normal (x, y) from LOG/truth/wall.yaml for a plane wall,
    else None."""
    path = os.path.join(log, "truth", "wall.yaml")
    if not os.path.exists(path):
        return None
    text = open(path).read()
    if not re.search(r"^type:\s*plane", text, re.M):
        return None
    m = re.search(r"normal:\s*\[([^\]]*)\]", text)
    if not m:
        return None
    n = np.array([float(v) for v in m.group(1).split(",")])[:2]
    return n / np.linalg.norm(n) if np.linalg.norm(n) > 0 else None


def unloading_slopes(log, A, taps, c_rod, joint_offset=JOINT_OFFSET_M, length=ROD_LENGTH_M):
    """The unloading line's slope over each tap's last frames (at most
    LINE_FRAMES, from its largest |Gamma| on; noiseless truth) over the rod
    law's -c, against three angles: the motor angle theta; the base's absolute
    angle yaw + theta; and phi = yaw + theta - (the chord's turn from the
    joint's motion), the tip held on a plane wall of normal n (it slides, it
    stays on the plane): n . dp_A + L (n . e_perp) dtheta_t = 0. Medians over
    the taps; None unless the wall is a plane."""
    n = plane_normal(log)
    if n is None or not np.isfinite(c_rod):
        return None
    P = load(os.path.join(log, "truth", "pose.csv"))
    t = A["stamp_ns"]
    x = np.interp(t, P["stamp_ns"], P["x"])
    y = np.interp(t, P["stamp_ns"], P["y"])
    # yaw of a level vehicle from its quaternion (interpolated componentwise:
    # the poses are 10 ms apart)
    yaw = 2 * np.arctan2(np.interp(t, P["stamp_ns"], P["qz"]),
                         np.interp(t, P["stamp_ns"], P["qw"]))
    xa, ya = x + joint_offset * np.cos(yaw), y + joint_offset * np.sin(yaw)
    th_abs = yaw + A["theta"]
    out = ([], [], [])
    for s, e in taps:
        kmax = s + int(np.argmax(np.abs(A["gamma"][s:e])))
        idx = np.arange(max(kmax, e - LINE_FRAMES), e)
        if len(idx) < 3:
            continue
        chord = th_abs[idx] + A["psi"][idx]
        ne = -np.sin(chord) * n[0] + np.cos(chord) * n[1]
        if np.min(np.abs(ne)) < 0.25:
            continue
        dn = (xa[idx] - xa[idx[0]]) * n[0] + (ya[idx] - ya[idx[0]]) * n[1]
        phi = th_abs[idx] + dn / (length * ne)
        for arr, o in zip((A["theta"][idx], th_abs[idx], phi), out):
            if np.ptp(arr) > 1e-9:
                o.append(np.polyfit(arr, A["gamma"][idx], 1)[0] / -c_rod)
    if not out[0]:
        return None
    return tuple(float(np.median(o)) for o in out)


def analyse(log, nowall, recon, sigma, model_std, quiet=False):
    A = load(os.path.join(log, "truth", "antenna.csv"))
    B = load(os.path.join(nowall, "truth", "antenna.csv"))
    F = load(os.path.join(recon, "frames.csv"))
    if len(A) != len(B) or not (A["stamp_ns"] == B["stamp_ns"]).all():
        raise SystemExit("%s / %s: haptic stamps differ" % (log, nowall))
    dtheta = np.abs(A["theta"] - B["theta"]).max()
    if dtheta > 1e-9:
        raise SystemExit("%s: motor angle differs without the wall (%.3g rad)" % (log, dtheta))
    if B["contact"].sum() > 0:
        raise SystemExit("%s: the moved wall is still touched" % nowall)
    PA = load(os.path.join(log, "truth", "pose.csv"))
    PB = load(os.path.join(nowall, "truth", "pose.csv"))
    dpose = max(np.abs(PA[c] - PB[c]).max() for c in ("x", "y", "z"))
    # frames.csv rows matched to truth rows by stamp
    pos = {int(s): i for i, s in enumerate(A["stamp_ns"])}
    sel = [(pos[int(s)], j) for j, s in enumerate(F["stamp_ns"]) if int(s) in pos]
    ia = np.array([p[0] for p in sel])
    jf = np.array([p[1] for p in sel])
    truth = A["contact"][ia] > 0.5
    det = F["contact"][jf] > 0.5
    theta = A["theta"][ia]
    gA = A["gamma"][ia]
    gB = B["gamma"][ia]
    delta = gA - gB
    gm = F["gamma"][jf]
    gfree = F["gamma_free"][jf]
    n = len(truth)
    n_true = truth.sum()
    tp = (truth & det).sum()
    prec_main = tp / max(det.sum(), 1)
    rec_main = tp / max(n_true, 1)

    taps = runs(truth)
    tap_of = -np.ones(n, dtype=int)
    for k, (s, e) in enumerate(taps):
        tap_of[s:e] = k
    # distance (frames) to the nearest contact frame
    cidx = np.where(truth)[0]
    dist = np.full(n, 10 ** 9)
    if len(cidx):
        ins = np.searchsorted(cidx, np.arange(n))
        lo = cidx[np.clip(ins - 1, 0, len(cidx) - 1)]
        hi = cidx[np.clip(ins, 0, len(cidx) - 1)]
        dist = np.minimum(np.abs(np.arange(n) - lo), np.abs(np.arange(n) - hi))

    # Missed frames: side (nearer the tap's first or last frame) and Delta.
    miss = np.where(truth & ~det)[0]
    split = {"on": [0, 0], "off": [0, 0]}
    for i in miss:
        s, e = taps[tap_of[i]]
        side = "on" if (i - s) <= (e - 1 - i) else "off"
        split[side][0 if abs(delta[i]) < 2 * sigma else 1] += 1

    # Grazing taps (at most 3 contact frames, at the sweep's end) missed whole.
    grazing = [(s, e) for s, e in taps if e - s <= 3]
    grazing_missed = sum(e - s for s, e in grazing if not det[s:e].any())
    # Detected taps without a true contact frame in or next to them whose
    # moment departs from the no-wall run's by more than 5 sigma: the wall
    # touched the rod between two frames' stamps (the truth's flag, sampled at
    # the stamps, misses it).
    unflagged = 0
    for s, e in runs(det):
        if not truth[max(s - 1, 0):e + 1].any() and np.abs(delta[s:e]).max() > 5 * sigma:
            unflagged += e - s
    prec_main_touch = (tp + unflagged) / max(det.sum(), 1)

    # Ringing after the release: Delta on free frames 1-5 after a tap.
    ring = []
    for s, e in taps:
        for i in range(e, min(e + 5, n)):
            if truth[i]:
                break
            ring.append(delta[i])
    ring_rms = math.sqrt(np.mean(np.square(ring))) if ring else float("nan")

    # The detector's free-model error on quiet free frames.
    q = (~truth) & (dist >= 8)
    q[:100] = False
    res = (gm - gfree)[q]
    model_rms = math.sqrt(max(np.var(res) - sigma ** 2, 0.0))
    noise_rms = float(np.std((gm - gA)[q]))

    # Halves: each free gap is split at its middle; the onset half of a tap is
    # the free frames before it back to that middle and its frames up to its
    # middle, the release half the rest.
    onset_half = np.zeros(n, dtype=bool)
    prev_end = 0
    for k, (s, e) in enumerate(taps):
        mid_gap = (prev_end + s) // 2 if k > 0 else 0
        onset_half[mid_gap:s + (e - s + 1) // 2] = True
        prev_end = e

    # Oracle on the onset half: the free moment before the impact is the
    # no-wall run's, exactly.
    r = gm - gB
    o1 = oracle(r[onset_half], sigma, truth[onset_half])
    rng = np.random.default_rng(12345)
    r2 = r + model_std * rng.standard_normal(n)
    o2 = oracle(r2[onset_half], math.hypot(sigma, model_std), truth[onset_half])
    m_on = (truth & ~det & onset_half).sum()
    f_on = (det & ~truth & onset_half).sum()
    m_off = (truth & ~det & ~onset_half).sum()
    f_off = (det & ~truth & ~onset_half).sum()

    # The onset's bound from the loading line: Gamma = alpha + beta theta over
    # the tap's frames up to its largest |Delta| (the noiseless truth), met
    # with the free moment, linear between the last free and the first
    # contact frame.
    stamps = A["stamp_ns"][ia] * 1e-9
    dt_frame = np.median(np.diff(stamps))
    exp_on, exp_on_m, ok_on = [], [], [0, 0]
    # The release: free frames after the tap whose noiseless moment still
    # lies on the unloading line (within 2 sigma of the measured line): the
    # moment cannot tell them from held frames.
    amb = []
    rel = []
    rng_rel = np.random.default_rng(4321)
    # The rod's stiffness c = 3EI/L from the truth (Gamma = c psi).
    big = np.abs(A["psi"]) > 1e-4
    c_rod = float(np.median(A["gamma"][big] / A["psi"][big])) if big.any() else float("nan")
    for s, e in taps:
        if e - s < 2 or s == 0 or e >= n:
            continue
        kmax = s + int(np.argmax(np.abs(delta[s:e])))
        idx = np.arange(s, min(max(kmax, s + 1) + 1, s + LINE_FRAMES))
        bd = boundary_bound(theta, gA, gB, sigma, idx, s - 1, s)
        bdm = boundary_bound(theta, gA, gB, math.hypot(sigma, model_std), idx, s - 1, s)
        if bd is not None:
            ok, sd = bd
            dt_stamps = stamps[s] - stamps[s - 1]
            rate = abs(theta[s] - theta[s - 1]) / dt_stamps if dt_stamps > 0 else 0.0
            if rate > 1e-6:
                exp_on.append(math.sqrt(2 / math.pi) * sd / rate / dt_frame)
                exp_on_m.append(math.sqrt(2 / math.pi) * bdm[1] / rate / dt_frame)
                ok_on[1] += 1
                ok_on[0] += ok
        rb = release_bound(theta, gA, stamps, sigma, model_std, c_rod, kmax, s, e, truth, rng_rel)
        if rb is not None:
            rel.append(rb)
        idx = np.arange(min(kmax, e - 2), e)
        th = theta[idx]
        X = np.vstack([np.ones(len(idx)), th]).T
        coef = np.linalg.lstsq(X, gA[idx], rcond=None)[0]
        XtXi = np.linalg.inv(X.T @ X)
        m = 0
        for j in range(e, min(e + 10, n)):
            if truth[j]:
                break
            x = np.array([1.0, theta[j]])
            sd = math.sqrt(sigma ** 2 * (1 + x @ XtXi @ x))
            if abs(gA[j] - x @ coef) < 2 * sd:
                m += 1
            else:
                break
        amb.append(m)
    # Release-half errors split by what the moment-angle relation shows: a
    # missed contact frame is sub-noise when the contact's moment left at it
    # (the unloading line above the release moment, |beta (theta - theta*)|)
    # is below 2 sigma, counted as the probability of that over the release's
    # phase within the last frame interval (uniform); a false frame after the
    # release when its noiseless moment lies within 2 sigma of the tap's
    # unloading line.
    rel_of = {r["tap"][1]: r for r in rel}
    tap_ends = np.array([e for _, e in taps])
    rel_split = {"miss": [0, 0], "false": [0, 0]}
    for i in np.where((truth != det) & ~onset_half)[0]:
        if truth[i]:
            k = tap_of[i]
        else:
            k = int(np.searchsorted(tap_ends, i, side="right")) - 1
        if k < 0 or taps[k][1] not in rel_of:
            continue
        r = rel_of[taps[k][1]]
        line = r["a0"] + r["beta"] * theta[i]
        if truth[i]:
            e = taps[k][1]
            step = abs(r["beta"] * (theta[e] - theta[e - 1]))
            frames_before = abs(theta[i] - theta[e - 1]) / max(abs(theta[e] - theta[e - 1]),
                                                               1e-12)
            p_sub = float(np.clip(2 * sigma / max(step, 1e-12) - frames_before, 0.0, 1.0))
            rel_split["miss"][0] += p_sub
            rel_split["miss"][1] += 1 - p_sub
        else:
            rel_split["false"][0 if abs(gA[i] - line) < 2 * sigma else 1] += 1
    slopes = unloading_slopes(log, A, taps, c_rod)
    e_on = sum(exp_on)
    crb_rec = 1 - e_on / (2 * max(n_true, 1))
    crb_rec_m = 1 - sum(exp_on_m) / (2 * max(n_true, 1))
    out = dict(
        n_true=int(n_true), taps=len(taps), prec_main=prec_main, rec_main=rec_main,
        miss_on_sub=split["on"][0], miss_on_det=split["on"][1],
        miss_off_sub=split["off"][0], miss_off_det=split["off"][1],
        grazing=len(grazing), grazing_missed=int(grazing_missed), unflagged=int(unflagged),
        prec_main_touch=prec_main_touch,
        m_on=int(m_on), f_on=int(f_on), m_off=int(m_off), f_off=int(f_off),
        ring_rms=ring_rms, model_rms=model_rms, noise_rms=noise_rms,
        o1=o1, o2=o2, crb_on_tap=e_on / max(len(taps), 1),
        crb_rec=crb_rec, crb_rec_m=crb_rec_m, crb_on_tap_m=sum(exp_on_m) / max(len(taps), 1),
        line_ok=ok_on[0] / max(ok_on[1], 1),
        amb_mean=float(np.mean(amb)) if amb else float("nan"),
        amb_frac=float(np.mean(np.array(amb) > 0)) if amb else float("nan"),
        dpose=dpose,
        rel_fit_tap=float(np.mean([r["exp_fit"] for r in rel])) if rel else float("nan"),
        rel_fit_m_tap=float(np.mean([r["exp_fit_m"] for r in rel])) if rel else float("nan"),
        rel_rod_tap=float(np.mean([r["exp_rod"] for r in rel])) if rel else float("nan"),
        rel_mc_fit=float(np.mean([r["mc_fit"] for r in rel])) if rel else float("nan"),
        rel_mc_rod=float(np.mean([r["mc_rod"] for r in rel])) if rel else float("nan"),
        rel_beta=float(np.median([r["beta"] / r["beta_rod"] for r in rel])) if rel else float("nan"),
        rel_miss_sub=rel_split["miss"][0], rel_miss_det=rel_split["miss"][1],
        rel_false_sub=rel_split["false"][0], rel_false_det=rel_split["false"][1],
        slopes=slopes)
    if not quiet:
        print("contact frames %d in %d taps (%.1f per tap); path difference without the wall "
              "%.1f mm" % (n_true, len(taps), n_true / max(len(taps), 1), dpose * 1e3))
        print("detector: precision %.3f recall %.3f; onset half: %d missed, %d false; release "
              "half: %d missed, %d false" % (prec_main, rec_main, m_on, f_on, m_off, f_off))
        print("grazing taps (<= 3 frames) %d, frames missed with the whole tap %d; false "
              "frames in detected taps the truth does not flag but the moment shows (> 5 sigma "
              "off the no-wall run) %d: precision counting them %.3f"
              % (out["grazing"], grazing_missed, unflagged, prec_main_touch))
        print("missed onset-side frames with |Delta| < 2 sigma_n (%.2f mN m): %d of %d"
              % (2e3 * sigma, split["on"][0], split["on"][0] + split["on"][1]))
        print("free frames 1-5 after a release: Delta rms %.2f mN m (the ringing the wall "
              "leaves: the no-wall run is no reference after the onset)" % (ring_rms * 1e3))
        print("free-model error (quiet free frames): %.2f mN m rms; measured noise %.2f mN m"
              % (model_rms * 1e3, noise_rms * 1e3))
        print("onset-half oracle (free moment known), FT noise only: precision %.3f recall "
              "%.3f (k %.2f)" % o1)
        print("onset-half oracle, plus %.1f mN m white model error: precision %.3f recall "
              "%.3f (k %.2f)" % ((model_std * 1e3,) + o2))
        print("onset line bound: expected misclassified frames per onset %.2f; recall bound "
              "from the onsets alone %.3f (with the model error %.3f); line meets the free "
              "moment between the right frames on %.2f of the onsets"
              % (out["crb_on_tap"], crb_rec, crb_rec_m, out["line_ok"]))
        print("release: free frames still on the unloading line (2 sigma) per release %.2f; "
              "releases with at least one %.2f" % (out["amb_mean"], out["amb_frac"]))
        print("release line bound: expected misclassified frames per release %.2f fitted "
              "slope (with the model error %.2f), %.2f rod-law slope; oracle knowing the "
              "release moment %.2f fitted, %.2f rod law; fitted slope / rod law %.2f"
              % (out["rel_fit_tap"], out["rel_fit_m_tap"], out["rel_rod_tap"],
                 out["rel_mc_fit"], out["rel_mc_rod"], out["rel_beta"]))
        if slopes is not None:
            print("unloading slope over the rod law's -3EI/L (last frames, truth, median): "
                  "in the motor angle %.3f, the absolute angle %.3f, the angle with the "
                  "chord's turn from the joint's motion %.3f" % slopes)
        print("release half: missed %d (sub-noise %.1f), false %d (on the unloading line %d)"
              % (m_off, out["rel_miss_sub"], f_off, out["rel_false_sub"]))
    return out


def table(a):
    feeler = a.table[0]
    work = a.table[1]
    seeds = [int(s) for s in a.seeds.split(",")]
    print("case             seed taps main P/R     onset: miss(sub) false /tap  bound (+model) ok"
          "    release: miss false  rel.amb  oracle P/R   ring model  graz.miss unflag P'"
          "   release: miss(sub) false(on line) /tap  bound fit (+model) rod  oracle fit rod"
          "  slope/rod law: motor abs joint")
    for label, sc, sp, z, nz, sig in CASES:
        if not re.search(a.cases, label):
            continue
        for seed in seeds:
            key = re.sub(r"[,.]", "_", label) + "_s%d" % seed
            simset, recset = [], []
            if sp is not None:
                simset += ["--set", "motor.speed_rad_s=%g" % sp]
            if z is not None:
                simset += ["--set", "config.rod.damping_ratio=%g" % z]
                recset += ["--set", "rod.damping_ratio=%g" % z]
            if nz is not None:
                simset += ["--set", "config." + nz]
                recset += ["--set", nz]
            yaml = os.path.join(a.scenarios, sc + ".yaml")
            L = os.path.join(work, "logs", key)
            NW = os.path.join(work, "nowall", key)
            O = os.path.join(work, "out", key)
            for d, extra in ((L, []), (NW, ["--set", NOWALL[sc]])):
                if not os.path.exists(os.path.join(d, ".done")):
                    subprocess.run([feeler, "simulate", yaml, "-o", d, "--seed", str(seed)]
                                   + simset + extra, check=True, stdout=subprocess.DEVNULL)
                    open(os.path.join(d, ".done"), "w").close()
            for kv in a.recon_set or []:
                recset += ["--set", kv]
            subprocess.run([feeler, "reconstruct", L, "-o", O, "--no-report"] + recset,
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            o = analyse(L, NW, O, sig, a.model_std, quiet=True)
            print("%-16s %4d %4d %5.3f/%5.3f   %3d(%3d) %4d  %4.2f  %4.2f (%4.2f) %4.2f"
                  "         %3d %4d    %5.2f   %5.3f/%5.3f %5.1f %5.2f  %3d/%-3d %3d %5.3f"
                  "            %3d(%3.0f) %4d(%3d)  %4.2f  %4.2f (%4.2f) %4.2f        %4.2f %4.2f"
                  "    %s"
                  % (label, seed, o["taps"], o["prec_main"], o["rec_main"], o["m_on"],
                     o["miss_on_sub"], o["f_on"], (o["m_on"] + o["f_on"]) / max(o["taps"], 1),
                     o["crb_on_tap"], o["crb_on_tap_m"], o["line_ok"], o["m_off"], o["f_off"],
                     o["amb_mean"], o["o1"][0], o["o1"][1], o["ring_rms"] * 1e3,
                     o["model_rms"] * 1e3, o["grazing_missed"], o["grazing"], o["unflagged"],
                     o["prec_main_touch"], o["m_off"], o["rel_miss_sub"], o["f_off"],
                     o["rel_false_sub"], (o["m_off"] + o["f_off"]) / max(o["taps"], 1),
                     o["rel_fit_tap"], o["rel_fit_m_tap"], o["rel_rod_tap"], o["rel_mc_fit"],
                     o["rel_mc_rod"],
                     "%5.3f %5.3f %5.3f" % o["slopes"] if o["slopes"] else "    -     -     -"),
                  flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("paths", nargs="*", help="LOG NOWALL RECON")
    ap.add_argument("--sigma", type=float, default=0.001, help="FT Mz noise std, N m")
    ap.add_argument("--model-std", type=float, default=0.001,
                    help="white free-model error for the second oracle and bound, N m")
    ap.add_argument("--table", nargs=2, metavar=("FEELER_BIN", "WORKDIR"))
    ap.add_argument("--cases", default=".")
    ap.add_argument("--recon-set", action="append", metavar="KEY=VALUE",
                    help="a configuration override for the reconstruction only "
                         "(repeatable), e.g. contact.servo_drive=true")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--scenarios", default=os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "..", "data", "scenarios"))
    a = ap.parse_args()
    if a.table:
        table(a)
    elif len(a.paths) == 3:
        analyse(a.paths[0], a.paths[1], a.paths[2], a.sigma, a.model_std)
    else:
        ap.error("give LOG NOWALL RECON, or --table FEELER_BIN WORKDIR")


if __name__ == "__main__":
    sys.exit(main())
