#!/usr/bin/env python3
"""report.html for a `feeler reconstruct` output directory.

Usage: report.py OUTDIR [LOGDIR]
Reads OUTDIR/summary.json, frames.csv, contacts.csv (and LOGDIR/truth/antenna.csv
when present) and writes OUTDIR/report.html: a self-contained page (plots inlined
as PNG) with the map against the true wall, the moment and motor angle over time
with the detected taps, error histograms, the trajectory error over time
(with truth), the smoother's wall patches, the window's solve times, the
calibration estimates with their σ and the summary table.
"""
import base64
import html
import io
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.cm  # noqa: E402
import matplotlib.colors  # noqa: E402
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def load_csv(path):
    if not os.path.exists(path) or os.path.getsize(path) == 0:
        return None
    d = np.genfromtxt(path, delimiter=",", names=True)
    return np.atleast_1d(d) if d.size else None


def png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def main():
    out = sys.argv[1]
    log = sys.argv[2] if len(sys.argv) > 2 else None
    summary = json.load(open(os.path.join(out, "summary.json"), encoding="utf-8"))
    frames = load_csv(os.path.join(out, "frames.csv"))
    contacts = load_csv(os.path.join(out, "contacts.csv"))
    truth = load_csv(os.path.join(log, "truth", "antenna.csv")) if log else None
    figures = []

    # Map against the true wall, top view and wall-normal error over the wall.
    if contacts is not None:
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
        if truth is not None:
            tc = truth[truth["contact"] == 1]
            ax[0].plot(tc["cx"], tc["cy"], ".", ms=2, color="0.6", label="true contact points")
        ax[0].plot(contacts["x"], contacts["y"], ".", ms=3, color="C0", label="estimated")
        ax[0].set_xlabel("x (m)")
        ax[0].set_ylabel("y (m)")
        ax[0].set_title("top view")
        ax[0].axis("equal")
        ax[0].legend(loc="best", fontsize=8)
        pts = np.c_[contacts["x"], contacts["y"], contacts["z"]]
        centre = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
        along = (pts - centre) @ vt[0]
        err = np.full(len(along), np.nan)
        if frames is not None and "error_m" in frames.dtype.names:
            by_stamp = dict(zip(frames["stamp_ns"].astype(np.int64), frames["error_m"]))
            err = np.array([by_stamp.get(int(t), np.nan) for t in contacts["stamp_ns"].astype(np.int64)])
        sc = ax[1].scatter(along, contacts["z"], c=err * 1e3, s=6, cmap="viridis")
        fig.colorbar(sc, ax=ax[1], label="contact error (mm)")
        ax[1].set_xlabel("along the wall (m)")
        ax[1].set_ylabel("z (m)")
        ax[1].set_title("contacts over the wall, coloured by error against truth")
        figures.append(("Map against the true wall", png(fig)))

    # Γ and θ over time with the detected taps.
    if frames is not None:
        t = (frames["stamp_ns"] - frames["stamp_ns"][0]) * 1e-9
        fig, ax = plt.subplots(2, 1, figsize=(12, 5), sharex=True)
        ax[0].plot(t, frames["gamma"] * 1e3, lw=0.7, label="Γ measured")
        ax[0].plot(t, frames["gamma_free"] * 1e3, lw=0.7, label="Γ free rod (model)")
        c = frames["contact"] == 1
        ax[0].plot(t[c], frames["gamma"][c] * 1e3, ".", ms=2, color="C3", label="in contact")
        if truth is not None and len(truth) == len(frames):
            ax[0].fill_between(t, 0, 1, where=truth["contact"] == 1, color="C2", alpha=0.15,
                               transform=ax[0].get_xaxis_transform(), label="true contact")
        ax[0].set_ylabel("Γ (mN·m)")
        ax[0].legend(loc="upper right", fontsize=8)
        ax[1].plot(t, frames["theta"], lw=0.7)
        ax[1].plot(t[c], frames["theta"][c], ".", ms=2, color="C3")
        ax[1].set_ylabel("θ (rad)")
        ax[1].set_xlabel("time (s)")
        figures.append(("Bending moment and motor angle, detected taps", png(fig)))

        if "error_m" in frames.dtype.names:
            err = frames["error_m"][np.isfinite(frames["error_m"])]
            if err.size:
                fig, ax = plt.subplots(figsize=(6, 3.5))
                ax.hist(err * 1e3, bins=40)
                ax.set_xlabel("contact-point error (mm)")
                ax.set_ylabel("frames")
                figures.append(("Contact-point error against truth", png(fig)))

    # Contact error against deflection, sweep speed and ROV speed (binned).
    by = summary.get("accuracy", {}).get("contact_error_by")
    if by:
        labels = {"psi_rad": "deflection |ψ| (rad)", "sweep_speed_rad_s": "sweep speed |θ̇| (rad/s)",
                  "rov_speed_m_s": "ROV speed (m/s)"}
        fig, ax = plt.subplots(1, len(by), figsize=(4 * len(by), 3.5), sharey=True)
        ax = np.atleast_1d(ax)
        for a, (var, bins) in zip(ax, by.items()):
            names = [k for k, b in bins.items() if b["count"] > 0]
            rms = [bins[k]["rms_m"] * 1e3 for k in names]
            p95 = [bins[k]["p95_m"] * 1e3 for k in names]
            x = np.arange(len(names))
            a.bar(x - 0.2, rms, 0.4, label="RMS")
            a.bar(x + 0.2, p95, 0.4, label="p95")
            a.set_xticks(x)
            a.set_xticklabels([f"{k}\n({bins[k]['count']})" for k in names], fontsize=7)
            a.set_xlabel(labels.get(var, var))
        ax[0].set_ylabel("tip contact error (mm)")
        ax[0].legend(fontsize=8)
        figures.append(("Contact error against deflection, sweep and ROV speed "
                        "(bins with their frame counts)", png(fig)))

    # Trajectory error against the true body position over time.
    tum_path = os.path.join(out, "trajectory.tum")
    truth_pose = load_csv(os.path.join(log, "truth", "pose.csv")) if log else None
    if truth_pose is not None and os.path.exists(tum_path) and os.path.getsize(tum_path) > 0:
        tum = np.atleast_2d(np.loadtxt(tum_path))
        tt = truth_pose["stamp_ns"] * 1e-9
        inside = (tum[:, 0] >= tt[0]) & (tum[:, 0] <= tt[-1])
        tum = tum[inside]
        if len(tum):
            e = np.c_[[tum[:, 1 + a] - np.interp(tum[:, 0], tt, truth_pose[c])
                       for a, c in enumerate(("x", "y", "z"))]].T
            mode = summary.get("estimator", {}).get("mode", "mocap")
            fig, ax = plt.subplots(figsize=(12, 3.5))
            t0 = tum[0, 0]
            for a, c in enumerate(("x", "y", "z")):
                ax.plot(tum[:, 0] - t0, e[:, a] * 1e3, lw=0.6, label=f"{c} error")
            ax.plot(tum[:, 0] - t0, np.linalg.norm(e, axis=1) * 1e3, lw=0.8, color="k",
                    label="|error|")
            ax.set_xlabel("time (s)")
            ax.set_ylabel("body position error (mm)")
            ax.legend(loc="upper right", fontsize=8)
            figures.append((f"Trajectory error against truth over time (poses: {mode})",
                            png(fig)))

    est = summary.get("estimator", {})

    # The smoother's wall patches over the wall: each a disc of its touched
    # radius at its centroid, coloured by its offset σ, with its contacts.
    patches = est.get("patches") or []
    if patches:
        cen = np.array([p["centroid_m"] for p in patches], dtype=float)
        pts = np.c_[contacts["x"], contacts["y"], contacts["z"]] if contacts is not None else cen
        centre = pts.mean(axis=0)
        horiz = (pts - centre)[:, :2]
        if len(horiz) > 1 and np.linalg.norm(horiz) > 0:
            _, _, vt = np.linalg.svd(horiz, full_matrices=False)
            u = np.r_[vt[0], 0.0]
        else:
            u = np.array([1.0, 0.0, 0.0])
        fig, ax = plt.subplots(figsize=(12, 4.5))
        if contacts is not None:
            ax.plot((pts - centre) @ u, pts[:, 2], ".", ms=2, color="0.6", label="contacts")
        std_mm = np.array([p.get("offset_std_m") or np.nan for p in patches], dtype=float) * 1e3
        norm = matplotlib.colors.Normalize(vmin=np.nanmin(std_mm) if np.isfinite(std_mm).any() else 0,
                                           vmax=np.nanmax(std_mm) if np.isfinite(std_mm).any() else 1)
        cmap = plt.get_cmap("plasma")
        for p, sd in zip(patches, std_mm):
            a = (np.array(p["centroid_m"]) - centre) @ u
            colour = cmap(norm(sd)) if np.isfinite(sd) else "C0"
            ax.add_patch(matplotlib.patches.Circle((a, p["centroid_m"][2]), max(p["radius_m"], 0.005),
                                                   fill=False, lw=1.2, color=colour))
            ax.annotate(str(p["contacts"]), (a, p["centroid_m"][2]), fontsize=6, ha="center",
                        va="center", color=colour)
        fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax,
                     label="patch offset σ (mm)")
        ax.set_xlabel("along the wall (m)")
        ax.set_ylabel("z (m)")
        ax.axis("equal")
        ax.legend(loc="upper right", fontsize=8)
        figures.append((f"Wall patches of the smoother ({len(patches)}; numbers: contacts per patch)",
                        png(fig)))

    # Window solve times, per keyframe, in replay order.
    solves = est.get("solve_ms_each") or []
    if not solves and est.get("solve_ms_file"):  # solve_ms.csv beside summary.json
        rows = load_csv(os.path.join(out, est["solve_ms_file"]))
        solves = list(rows["solve_ms"]) if rows is not None else []
    if solves:
        ms = np.array(solves, dtype=float)
        fig, ax = plt.subplots(1, 2, figsize=(12, 3.5), gridspec_kw={"width_ratios": [3, 1]})
        ax[0].plot(ms, lw=0.6)
        for q, style in ((50, "--"), (99, ":")):
            v = np.percentile(ms, q)
            ax[0].axhline(v, ls=style, color="k", lw=0.8, label=f"p{q} {v:.2f} ms")
        ax[0].set_xlabel("solve (one per keyframe)")
        ax[0].set_ylabel("solve time (ms)")
        ax[0].legend(loc="upper right", fontsize=8)
        ax[1].hist(ms, bins=40, orientation="horizontal")
        ax[1].set_xlabel("solves")
        figures.append((f"Sliding-window solve times ({len(ms)} solves)", png(fig)))

    # Calibration estimates with their σ.
    calib_html = ""
    cal = est.get("calibration")
    if cal and cal.get("estimates"):
        def num(v):
            return "—" if v is None else f"{v:.6g}"
        cal_rows = []
        for name, e in cal["estimates"].items():
            value = ("not observable" if e.get("value") is None
                     else f"{num(e['value'])} ± {num(e.get('std'))}")
            cal_rows.append(
                f"<tr><td>{html.escape(name)}</td><td>{html.escape(e.get('source', 'batch'))}</td>"
                f"<td>{html.escape(e.get('status', ''))}</td>"
                f"<td>{html.escape(value)}</td><td>{num(e.get('model_std'))}</td>"
                f"<td>{num(e.get('prior'))} ± {num(e.get('prior_std'))}</td>"
                f"<td>{num(e.get('std_over_prior'))}</td></tr>")
        calib_html = (f"<h2>Calibration ({html.escape(str(cal.get('states')))}; covariance "
                      f"{html.escape(str(cal.get('covariance')))})</h2><table><tr><th>state</th>"
                      "<th>source</th><th>status</th><th>estimate ± σ</th><th>model σ</th><th>prior ± σ</th>"
                      "<th>σ / prior σ</th></tr>" + "".join(cal_rows) + "</table>"
                      "<p>σ: the larger of the information matrix's and the tap-clustered "
                      "sandwich's; a state whose model σ exceeds half its prior's is not observed "
                      "by the log and is not applied. The FT moment zero is the contact filter's "
                      "(tracked on the free frames; its drift over the log, σ the larger of the "
                      "filter's and the zero's scatter about its line); the batch's knots are "
                      "what it left.</p>")

    rows = []

    def flat(prefix, d):
        for k, v in d.items():
            if isinstance(v, dict):
                flat(prefix + k + ".", v)
            elif isinstance(v, list) and (len(v) > 8 or any(isinstance(x, dict) for x in v)):
                # The patches and the per-solve times: their panels above.
                rows.append((prefix + k, f"({len(v)} entries)"))
            else:
                rows.append((prefix + k, v))

    flat("", summary)
    # Floats to 10 significant digits (summary.json has them round-trip exact);
    # null (a non-finite number) as None.
    def cell(v):
        return html.escape(f"{v:.10g}" if isinstance(v, float) else str(v))

    table = "".join(f"<tr><td>{html.escape(k)}</td><td>{cell(v)}</td></tr>" for k, v in rows)
    body = "".join(f"<h2>{title}</h2><img src='data:image/png;base64,{data}'/>" for title, data in figures)
    page = f"""<!doctype html><html><head><meta charset='utf-8'><title>feeler reconstruction</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}td{{padding:2px 10px}}
tr:nth-child(even){{background:#eee}}img{{max-width:100%}}</style></head><body>
<h1>feeler reconstruction</h1><p>log: {html.escape(summary.get('log', ''))}</p>
{calib_html}<h2>Summary</h2><table>{table}</table>{body}</body></html>"""
    with open(os.path.join(out, "report.html"), "w", encoding="utf-8") as f:
        f.write(page)


if __name__ == "__main__":
    main()
