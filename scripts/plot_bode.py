#!/usr/bin/python3
"""Bode plot of a feeler bench identification (feeler::ident::WriteIdentification).

Reads frf.csv (system,method,omega_rad_s,magnitude,phase_rad,coherence
[,relative_std]), tf.yaml (numerator/denominator of the fitted models, highest
power first) and summary.json (trustworthy bands) from a result directory and
writes bode.png: per system (motor, rod) the FFT and Welch estimates, the
fitted transfer function, the Welch coherence and the output-error model's
relative standard error, with the trustworthy band shaded.

    python3 scripts/plot_bode.py RESULT_DIR [-o bode.png]

Needs matplotlib (Debian: python3-matplotlib). tf.yaml is read with PyYAML if
installed, else with a small parser of the flat format the library writes.
"""
import argparse
import cmath
import csv
import math
import os
import sys


def read_frf(path):
    data = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            key = (row["system"], row["method"])
            d = data.setdefault(key, {"w": [], "mag": [], "phase": [], "coh": [], "rel": []})
            d["w"].append(float(row["omega_rad_s"]))
            d["mag"].append(float(row["magnitude"]))
            d["phase"].append(float(row["phase_rad"]))
            d["coh"].append(float(row["coherence"]))  # "nan" parses to NaN
            d["rel"].append(float(row.get("relative_std") or "nan"))
    return data


def parse_value(text):
    text = text.strip()
    if text.startswith("["):
        import ast
        text = text.replace(".nan", "None").replace(".inf", "1e999")
        return ast.literal_eval(text)
    try:
        return float(text)
    except ValueError:
        return text


def read_tf(path):
    try:
        import yaml  # type: ignore
        with open(path) as f:
            return yaml.safe_load(f) or {}
    except ImportError:
        pass
    out, current = {}, None
    with open(path) as f:
        for line in f:
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            if not line.startswith(" "):
                current = line.split(":")[0].strip()
                out[current] = {}
            else:
                key, _, value = line.strip().partition(":")
                out[current][key] = parse_value(value)
    return out


def evaluate(num, den, w):
    s = complex(0.0, w)
    n = sum(c * s ** (len(num) - 1 - i) for i, c in enumerate(num))
    d = sum(c * s ** (len(den) - 1 - i) for i, c in enumerate(den))
    return n / d


def unwrap(phases):
    out, offset = [], 0.0
    for i, p in enumerate(phases):
        if i:
            offset -= 2 * math.pi * round((p - phases[i - 1]) / (2 * math.pi))
        out.append(p + offset)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result_dir")
    ap.add_argument("-o", "--output", default=None, help="default RESULT_DIR/bode.png")
    args = ap.parse_args()
    frf_path = os.path.join(args.result_dir, "frf.csv")
    tf_path = os.path.join(args.result_dir, "tf.yaml")
    if not os.path.exists(frf_path):
        sys.exit("plot_bode: no frf.csv in " + args.result_dir)
    frf = read_frf(frf_path)
    tf = read_tf(tf_path) if os.path.exists(tf_path) else {}
    summary = {}
    summary_path = os.path.join(args.result_dir, "summary.json")
    if os.path.exists(summary_path):
        import json
        with open(summary_path, encoding="utf-8") as f:
            summary = json.load(f)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    systems = sorted({s for s, _ in frf}, key=lambda s: (s != "motor", s))
    fig, axes = plt.subplots(3, len(systems), figsize=(6 * len(systems), 9),
                             sharex="col", squeeze=False)
    for col, system in enumerate(systems):
        ax_mag, ax_ph, ax_coh = axes[0][col], axes[1][col], axes[2][col]
        for method, style in (("fft", "."), ("welch", "-")):
            d = frf.get((system, method))
            if not d:
                continue
            ax_mag.loglog(d["w"], d["mag"], style, ms=2, label=method)
            ax_ph.semilogx(d["w"], [math.degrees(p) for p in d["phase"]], style, ms=2,
                           label=method)
            if method == "welch":
                ax_coh.semilogx(d["w"], d["coh"], "-", label="welch γ²")
        d = frf.get((system, "oe"))
        if d:
            ax_coh.semilogx(d["w"], [min(r, 1.0) for r in d["rel"]], "g-",
                            label="model relative std")
        band = (summary.get(system) or {}).get("trustworthy_band_rad_s")
        if band and band[1] > band[0]:
            for ax in (ax_mag, ax_ph, ax_coh):
                ax.axvspan(band[0], band[1], color="g", alpha=0.06)
            for lo, hi in (summary.get(system) or {}).get("uncertain_within_band_rad_s", []):
                for ax in (ax_mag, ax_ph, ax_coh):
                    ax.axvspan(lo, hi, color="r", alpha=0.06)
        model = tf.get(system) or {}
        if model.get("numerator") and model.get("denominator"):
            ws = sorted(w for m in ("fft", "welch", "oe")
                        for w in frf.get((system, m), {"w": []})["w"])
            if ws:
                lo, hi = math.log10(ws[0]), math.log10(ws[-1])
                grid = [10 ** (lo + (hi - lo) * i / 400) for i in range(401)]
                h = [evaluate(model["numerator"], model["denominator"], w) for w in grid]
                ph = unwrap([cmath.phase(v) for v in h])
                # Align the model's phase branch with the data's at the first point.
                d = frf.get((system, "welch")) or frf.get((system, "fft"))
                if d:
                    ph0 = cmath.phase(evaluate(model["numerator"], model["denominator"], d["w"][0]))
                    k = round((d["phase"][0] - ph0) / (2 * math.pi))
                    ph = [p + 2 * math.pi * k for p in ph]
                fit = model.get("fit_percent")
                label = "fit" + (" (%.1f %%)" % fit if isinstance(fit, float) else "")
                ax_mag.loglog(grid, [abs(v) for v in h], "k--", lw=1, label=label)
                ax_ph.semilogx(grid, [math.degrees(p) for p in ph], "k--", lw=1, label=label)
        ax_mag.set_title("%s: %s → %s" % (system, model.get("input", "u"),
                                          model.get("output", "y")))
        ax_mag.set_ylabel("|H|")
        ax_ph.set_ylabel("phase (deg)")
        ax_coh.set_ylabel("coherence / relative std")
        ax_coh.set_ylim(0, 1.05)
        ax_coh.set_xlabel("ω (rad/s)")
        for ax in (ax_mag, ax_ph, ax_coh):
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    out = args.output or os.path.join(args.result_dir, "bode.png")
    fig.savefig(out, dpi=120)
    print("plot_bode: wrote", out)


if __name__ == "__main__":
    main()
