#!/usr/bin/env python3
"""Per-effect table of a diagnosis self-test campaign (after `feeler campaign merge`).

Reads DIR/runs.csv (data/campaigns/diagnosis_selftest.yaml run and merged into DIR)
and prints a markdown table: per injected effect the runs, the rank of the injected
effect (median; "–" where the log was reported clean or the effect has no candidate),
the top-1 share, the median relative parameter error of the injected effect's fit
(every run, named or not, as `campaign merge` counts it) and its p95 of |error|, the
share within 10 %, and what the other logs were named; for `none`, the logs reported
clean. Only the standard library (no numpy).

  /usr/bin/python3 scripts/diagnosis_selftest_table.py out/selftest [--by-scenario]
      [--shard=I/N]    # only the runs of index k with k mod N = I
"""
import collections
import csv
import math
import sys


def median(xs):
    xs = sorted(xs)
    n = len(xs)
    if n == 0:
        return float("nan")
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def quantile(xs, q):
    xs = sorted(xs)
    if not xs:
        return float("nan")
    return xs[min(len(xs) - 1, int(math.ceil(q * len(xs))) - 1)]


def main(argv):
    if len(argv) < 2:
        print(__doc__)
        return 2
    by_scenario = "--by-scenario" in argv
    shard, shards = 0, 1
    for a in argv:
        if a.startswith("--shard="):
            shard, shards = (int(x) for x in a.split("=", 1)[1].split("/"))
    with open(argv[1] + "/runs.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f)
                if r["status"] == "ok" and int(r["index"]) % shards == shard]
    groups = collections.OrderedDict()
    for r in rows:
        key = (r["effect"], r["scenario"]) if by_scenario else (r["effect"], "")
        groups.setdefault(key, []).append(r)
    head = "| injected effect | " + ("scenario | " if by_scenario else "")
    print(head + "runs | rank of the injected effect (median; per run) | top-1 | "
          "parameter: median rel. error (p95 of abs) | within 10 % | named instead |")
    print("|" + " --- |" * (8 if by_scenario else 7))
    for (effect, scenario), rs in groups.items():
        n = len(rs)
        named = collections.Counter(r["diagnosed"] for r in rs)
        cells = [effect] + ([scenario] if by_scenario else []) + [str(n)]
        if effect == "none":
            clean = named.get("clean", 0)
            others = ", ".join(f"{k} {v}" for k, v in named.items() if k != "clean")
            cells += [f"reported clean {clean}/{n}", "", "", "", others]
        else:
            ranks = [int(r["injected_rank"]) for r in rs if r["injected_rank"]]
            per_run = "".join(
                (r["injected_rank"] or "–") + " " for r in rs).strip()
            top1 = sum(1 for r in rs if r["injected_rank"] == "1")
            rel = []
            for r in rs:
                try:
                    v, p = float(r["value"]), float(r["parameter"])
                except ValueError:
                    continue
                if v != 0:
                    rel.append((p - v) / abs(v))
            rank_text = (f"{median(ranks):g}" if ranks else "–") + f" ({per_run})"
            err = (f"{100 * median(rel):+.2f} % ({100 * quantile([abs(x) for x in rel], 0.95):.1f} %)"
                   if rel else "")
            within = (f"{100 * sum(abs(x) <= 0.1 for x in rel) / len(rel):.0f} %" if rel else "")
            others = ", ".join(f"{k} {v}" for k, v in named.most_common() if k != effect)
            cells += [rank_text, f"{top1}/{n}", err, within, others]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
