#!/usr/bin/env python3
"""Which draws of a diagnosis self-test the logs can show at all (the oracle gain).

For every run of the chosen cells (injected effect × scenario) of a merged self-test
campaign, the run's log is diagnosed once more with the injected effect scored at its
TRUE value, not fitted (`feeler diagnose LOG --evaluate EFFECT=VALUE --evaluate-only`,
with the run's own diagnose arguments): the held-out gain the model would see with the
effect exactly right, its BIC penalty (ln N_eff per parameter the candidate's fit takes)
and the closure, against the selection's significance rule (penalised gain > 0 and
closure >= min_closure). The true value comes from the campaign (the draw's value; the
lever arm's vector from the simulate step's arguments); `feeler diagnose` itself never
reads it from the log or truth/.

A draw whose oracle gain is below the rule is not observable on its log: the injected
value is too small for the log's excitation and noise, and no method could name it from
this likelihood. A draw above the rule that was reported clean or named otherwise is a
miss of the method.

  /usr/bin/python3 scripts/diagnosis_oracle.py OUT --cells stiffness_scale:pool_wall,...
      [--feeler build/feeler]

OUT is a campaign directory after `feeler campaign merge OUT` (runs.csv, runs/*.json;
a run's log is OUT/work/ID/log with `campaign run --keep`, else it is simulated again
from the run's recorded arguments, the same seed, and removed after). The oracle's
diagnoses go to OUT/oracle/ID/ (kept: re-running reuses them). Prints one table per cell (per draw: value, what was named, the injected
effect's rank and fit, the oracle gain, penalty, closure and verdict) and a summary:
per cell the draws observable, of those named first, and of those within 10 %.
Only the standard library.
"""
import csv
import json
import os
import re
import shutil
import subprocess
import sys


def true_value(run):
    """The injected effect's value as `--evaluate` takes it (a list)."""
    effect = run["effect"]
    if effect == "mocap_lever_arm":
        for step in run["steps"]:
            if step["name"] != "simulate":
                continue
            for a in step["argv"]:
                m = re.match(r"effects\.lever_arm_m=\[(.*)\]$", a)
                if m:
                    return [float(x) for x in m.group(1).split(",")]
        return None
    return [float(run["value"])]


def step_args(run, name):
    for step in run["steps"]:
        if step["name"] == name:
            return list(step["argv"])
    return None


def run_feeler(feeler, argv, rid):
    r = subprocess.run([feeler] + argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       text=True)
    if r.returncode != 0:
        sys.stderr.write(f"{rid}: {' '.join(argv[:2])}: {r.stderr.strip()}\n")
    return r.returncode == 0


def oracle(run, out_dir, feeler):
    """The summary.json of the run's log diagnosed with the truth evaluated."""
    dest = os.path.join(out_dir, "oracle", run["id"])
    summary = os.path.join(dest, "summary.json")
    if not os.path.exists(summary):
        argv = step_args(run, "diagnose")
        value = true_value(run)
        if argv is None or value is None:
            return None
        # The campaign keeps a run's log only with --keep: else the log is
        # simulated again from the run's own arguments (fixed seed: the same
        # log) and removed afterwards.
        log, fresh = argv[1], None
        if not os.path.exists(log):
            sim = step_args(run, "simulate")
            if sim is None:
                return None
            fresh = os.path.join(dest, "log")
            sim[sim.index("-o") + 1] = fresh
            if not run_feeler(feeler, sim, run["id"]):
                return None
            argv[1] = fresh
        argv[argv.index("-o") + 1] = dest
        argv += ["--evaluate", run["effect"] + "=" + ",".join(repr(x) for x in value),
                 "--evaluate-only"]
        ok = run_feeler(feeler, argv, run["id"])
        if fresh:
            shutil.rmtree(fresh, ignore_errors=True)
        if not ok:
            return None
    with open(summary) as f:
        return json.load(f)


def main(argv):
    if len(argv) < 2 or not any(a.startswith("--cells=") or a == "--cells" for a in argv):
        print(__doc__)
        return 2
    out_dir = argv[1]
    feeler = "build/feeler"
    cells = []
    it = iter(argv[2:])
    for a in it:
        if a.startswith("--cells"):
            spec = a.split("=", 1)[1] if "=" in a else next(it)
            cells = [tuple(c.split(":", 1)) for c in spec.split(",") if c]
        elif a.startswith("--feeler"):
            feeler = a.split("=", 1)[1] if "=" in a else next(it)
    with open(os.path.join(out_dir, "runs.csv"), newline="") as f:
        rows = {r["id"]: r for r in csv.DictReader(f) if r["status"] == "ok"}
    summary = []
    for effect, scenario in cells:
        runs = []
        for rid, row in sorted(rows.items(), key=lambda kv: int(kv[1]["index"])):
            if row["effect"] != effect or row["scenario"] != scenario:
                continue
            with open(os.path.join(out_dir, "runs", rid + ".json")) as f:
                runs.append((row, json.load(f)))
        print(f"\n{effect} on {scenario}\n")
        print("| draw (seed) | true value | named | rank | fitted | error | oracle gain | "
              "penalty | oracle closure | observable |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        n_obs = n_first = n_within = n_first_unobs = 0
        for row, run in runs:
            s = oracle(run, out_dir, feeler)
            value = true_value(run)
            try:
                fitted = float(row["parameter"])
                err = (fitted - value[0]) / abs(value[0]) if value[0] != 0 else float("nan")
            except ValueError:
                fitted, err = float("nan"), float("nan")
            first = row["injected_rank"] == "1"
            if s is None or not s.get("evaluated"):
                ev = None
            else:
                ev = s["evaluated"][0]
            observable = bool(ev and ev["significant"])
            n_obs += observable
            n_first += observable and first
            n_within += observable and first and abs(err) <= 0.1
            n_first_unobs += (not observable) and first
            vtext = ("(" + ", ".join(f"{1e3 * x:.1f}" for x in value) + ") mm"
                     if len(value) > 1 else f"{value[0]:.5g}")
            print(f"| {run['draw']} ({run['seed']}) | {vtext} | {row['diagnosed']} | "
                  f"{row['injected_rank'] or '–'} | {fitted:.5g} | {100 * err:+.1f} % | "
                  + (f"{ev['heldout_gain']:.1f} | {ev['penalty']:.1f} | "
                     f"{100 * ev['closure']:.0f} % | {'yes' if observable else 'no'} |"
                     if ev else "– | – | – | (failed) |"))
        summary.append((effect, scenario, len(runs), n_obs, n_first, n_within,
                        n_first_unobs))
    print("\n| injected effect | scenario | runs | observable (oracle) | of those named first"
          " | of those within 10 % | named first though not observable |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for e, sc, n, o, f1, w, fu in summary:
        print(f"| {e} | {sc} | {n} | {o}/{n} | {f1}/{o} | {w}/{o} | {fu} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
