#!/usr/bin/env python3
"""Bad-input sweep of the feeler CLI: malformed inputs across every verb.

    /usr/bin/python3 scripts/bad_input_sweep.py [--feeler build/feeler]
        [--timeout 60] [--work DIR] [--keep] [--quick]

Builds a short simulated log (pool_wall, 8 s), a bench log (bench_air_chirp,
6 s) and a bag of the first, then runs each verb on damaged copies: truncated,
emptied, garbled and re-headed CSV files, lines of 2 MB, non-finite fields,
missing files, directories in their place; bad log.yaml and --config files
(invalid YAML, duplicate and unknown keys, out-of-range values, a directory,
/dev/zero); bad --set values and flags; truncated, bit-flipped and fake bags
(uncompressed, lz4 and bz2); unwritable outputs.

Every case is classified from its exit code and stderr:
  clean      rc 0, 1 or 2 (the documented convention: ok / run failed / bad
             usage or input) and no sanitizer report;
  crash      killed by a signal or any other rc;
  hang       still running after --timeout seconds (killed);
  sanitizer  a sanitizer report on stderr (with a sanitizer build of feeler:
             FEELER=build-asan/feeler), whatever the rc.
Prints one line per case that is not clean, then a table per verb. Exit
status 1 if any case is not clean. Random edits use fixed seeds.
"""
import argparse
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SANITIZER_MARKS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:",
                   "SUMMARY: UndefinedBehaviorSanitizer")
CSV_FILES = ["haptic.csv", "mocap.csv", "imu.csv", "depth.csv", "motor_cmd.csv"]


class Sweep:
    def __init__(self, feeler, timeout, work):
        self.feeler = feeler
        self.timeout = timeout
        self.work = work
        self.results = []  # (verb, case, outcome, rc, seconds, last stderr line)
        self.counter = 0

    def out(self, tag):
        self.counter += 1
        return os.path.join(self.work, "out", "%04d_%s" % (self.counter, tag))

    def run(self, verb, case, args, stdin=None):
        cmd = [self.feeler] + args
        t0 = time.time()
        try:
            p = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, timeout=self.timeout,
                               start_new_session=True)
            rc, err = p.returncode, p.stderr.decode("utf-8", "replace")
        except subprocess.TimeoutExpired as e:
            rc, err = None, (e.stderr or b"").decode("utf-8", "replace")
        seconds = time.time() - t0
        if any(m in err for m in SANITIZER_MARKS):
            outcome = "sanitizer"
        elif rc is None:
            outcome = "hang"
        elif rc in (0, 1, 2):
            outcome = "clean"
        else:
            outcome = "crash"
        lines = [l for l in err.strip().splitlines() if l.strip()]
        last = lines[-1][:160] if lines else ""
        self.results.append((verb, case, outcome, rc, seconds, last))
        if outcome != "clean":
            print("%-9s %-11s %-45s rc=%s %s" % (outcome, verb, case, rc, last), flush=True)
        return rc

    def table(self):
        verbs = []
        for r in self.results:
            if r[0] not in verbs:
                verbs.append(r[0])
        kinds = ["clean", "crash", "hang", "sanitizer"]
        print("\n| verb | inputs tried | clean exits (rc 0 / 1 / 2) | crashes | hangs "
              "| sanitizer reports |")
        print("|---|---|---|---|---|---|")
        total = {k: 0 for k in kinds}
        for v in verbs + ["all"]:
            rs = [r for r in self.results if v == "all" or r[0] == v]
            n = {k: sum(1 for r in rs if r[2] == k) for k in kinds}
            by_rc = [sum(1 for r in rs if r[2] == "clean" and r[3] == c) for c in (0, 1, 2)]
            name = "**all**" if v == "all" else "`%s`" % v
            print("| %s | %d | %d (%d / %d / %d) | %d | %d | %d |" %
                  (name, len(rs), n["clean"], by_rc[0], by_rc[1], by_rc[2], n["crash"],
                   n["hang"], n["sanitizer"]))
            if v == "all":
                total = n
        return total["crash"] + total["hang"] + total["sanitizer"]


# ---- damaged copies ---------------------------------------------------------


def copy_log(src, dst):
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(src, dst)
    shutil.rmtree(os.path.join(dst, "truth"), ignore_errors=True)  # evaluation off
    return dst


def read(path):
    with open(path, "rb") as f:
        return f.read()


def write(path, data):
    with open(path, "wb") as f:
        f.write(data)


def csv_edits(seed):
    """name -> function(bytes) -> bytes, for one CSV file."""
    def truncated(b):
        return b[:len(b) // 2]

    def truncated_in_header(b):
        return b[:5]

    def header_only(b):
        return b.split(b"\n", 1)[0] + b"\n"

    def empty(b):
        return b""

    def wrong_header(b):
        head, rest = b.split(b"\n", 1)
        return head.replace(b",", b";", 1) + b"\n" + rest

    def garbled_1pct(b):
        r = random.Random(seed)
        a = bytearray(b)
        for _ in range(max(1, len(a) // 100)):
            a[r.randrange(len(a))] = r.randrange(256)
        return bytes(a)

    def binary_junk(b):
        r = random.Random(seed + 1)
        return bytes(r.randrange(256) for _ in range(65536))

    def long_line(b):
        head, rest = b.split(b"\n", 1)
        return head + b"\n" + b"1" * (2 << 20) + b"\n" + rest

    def nonfinite_fields(b):
        lines = b.split(b"\n")
        for i in range(1, len(lines), 7):
            f = lines[i].split(b",")
            if len(f) > 1:
                f[-1] = [b"nan", b"inf", b"-inf", b"1e999", b""][i % 5]
                lines[i] = b",".join(f)
        return b"\n".join(lines)

    def extra_columns(b):
        lines = b.split(b"\n")
        for i in range(1, len(lines), 3):
            if lines[i]:
                lines[i] += b",1,2"
        return b"\n".join(lines)

    def stamps_reversed(b):
        head, rest = b.split(b"\n", 1)
        rows = [l for l in rest.split(b"\n") if l]
        stamps = [l.split(b",", 1)[0] for l in rows]
        return head + b"\n" + b"\n".join(s + b"," + l.split(b",", 1)[1]
                                         for s, l in zip(reversed(stamps), rows)) + b"\n"

    def huge_stamps(b):
        lines = b.split(b"\n")
        for i in range(1, len(lines), 11):
            f = lines[i].split(b",", 1)
            if len(f) == 2:
                f[0] = [b"9223372036854775807", b"-9223372036854775808",
                        b"99999999999999999999", b"-1"][i % 4]
                lines[i] = b",".join(f)
        return b"\n".join(lines)

    def crlf_nul(b):
        return b.replace(b"\n", b"\r\n").replace(b"0,", b"0\x00,", 3)

    return {
        "truncated": truncated, "truncated_in_header": truncated_in_header,
        "header_only": header_only, "empty": empty, "wrong_header": wrong_header,
        "garbled_1pct": garbled_1pct, "binary_junk": binary_junk,
        "long_line_2MB": long_line, "nonfinite_fields": nonfinite_fields,
        "extra_columns": extra_columns, "stamps_reversed": stamps_reversed,
        "huge_stamps": huge_stamps, "crlf_and_nul": crlf_nul,
    }


BAD_YAML = {
    "invalid_yaml": "rod: {length_m: [1, 2\n",
    "tab_indent": "rod:\n\tlength_m: 0.5\n",
    "unknown_key": "rod:\n  lenght_m: 0.5\n",
    "duplicate_key": "rod:\n  length_m: 0.5\n  length_m: 0.6\n",
    "out_of_range": "sensors:\n  mocap:\n    max_gap_s: 1.0e+10\n",
    "wrong_type": "rod:\n  length_m: long\n",
    "nan_value": "rod:\n  length_m: .nan\n",
    "list_root": "- 1\n- 2\n",
    "anchors_bomb": "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a]\n"
                    "c: &c [*b, *b, *b, *b, *b, *b]\nd: [*c, *c, *c, *c, *c, *c]\n",
    "binary": "\x00\x01\x02rod\xff\xfe",
}

BAD_LOG_YAML = {
    "invalid_yaml": "setup: [\n",
    "unknown_key": "setupp: mission\n",
    "duplicate_key": "setup: mission\nsetup: bench\n",
    "bad_setup": "setup: moon\n",
    "config_missing": "config: no_such_file.yaml\n",
    "config_is_dir": "config: .\n",
    "empty": "",
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--feeler", default=os.path.join(ROOT, "build", "feeler"))
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--work", default=None)
    ap.add_argument("--keep", action="store_true", help="keep the work directory")
    ap.add_argument("--cases", default=None, help="write every case to this TSV file")
    ap.add_argument("--quick", action="store_true",
                    help="reconstruct and decode only on the damaged logs")
    opt = ap.parse_args()
    work = opt.work or tempfile.mkdtemp(prefix="feeler_sweep_")
    os.makedirs(os.path.join(work, "out"), exist_ok=True)
    s = Sweep(os.path.abspath(opt.feeler), opt.timeout, work)
    scen = os.path.join(ROOT, "data", "scenarios")
    log = os.path.join(work, "log")
    bench = os.path.join(work, "bench")
    bag = os.path.join(work, "log.bag")
    t0 = time.time()
    for cmd in ([s.feeler, "simulate", os.path.join(scen, "pool_wall.yaml"), "-o", log,
                 "--duration", "8", "--bag", bag],
                [s.feeler, "simulate", os.path.join(scen, "bench_air_chirp.yaml"), "-o",
                 bench, "--duration", "6"]):
        if subprocess.run(cmd, stdout=subprocess.DEVNULL).returncode != 0:
            sys.exit("sweep: cannot make the base logs: " + " ".join(cmd))

    def log_verbs(tag, path, bench_log=False):
        s.run("reconstruct", tag, ["reconstruct", path, "-o", s.out("r"), "--no-report"])
        s.run("decode", tag, ["decode", path, "-o", s.out("d") + ".csv"])
        if opt.quick:
            return
        s.run("convert", tag, ["convert", path, s.out("c") + ".bag"])
        s.run("diagnose", tag, ["diagnose", path, "-o", s.out("g"), "--folds", "2"])
        if bench_log:
            s.run("identify", tag, ["identify", path, "-o", s.out("i"), "--no-plot"])

    # Damaged CSV files of the mission log (and of the bench log for identify).
    for i, f in enumerate(CSV_FILES):
        for name, edit in csv_edits(100 + i).items():
            d = copy_log(log, os.path.join(work, "bad_log"))
            write(os.path.join(d, f), edit(read(os.path.join(d, f))))
            log_verbs("%s:%s" % (f, name), d)
        for name, how in (("missing", "rm"), ("a_directory", "dir")):
            d = copy_log(log, os.path.join(work, "bad_log"))
            os.remove(os.path.join(d, f))
            if how == "dir":
                os.mkdir(os.path.join(d, f))
            log_verbs("%s:%s" % (f, name), d)
    for f in ("haptic.csv", "motor_cmd.csv"):
        for name, edit in csv_edits(200).items():
            d = copy_log(bench, os.path.join(work, "bad_bench"))
            write(os.path.join(d, f), edit(read(os.path.join(d, f))))
            s.run("identify", "bench %s:%s" % (f, name),
                  ["identify", d, "-o", s.out("i"), "--no-plot"])
    # log.yaml.
    for name, text in BAD_LOG_YAML.items():
        d = copy_log(log, os.path.join(work, "bad_log"))
        write(os.path.join(d, "log.yaml"), text.encode())
        log_verbs("log.yaml:" + name, d)
    # --config and --set.
    for name, text in BAD_YAML.items():
        cfg = os.path.join(work, "bad_%s.yaml" % name)
        write(cfg, text.encode("latin-1"))
        for verb, extra in (("reconstruct", ["--no-report"]), ("decode", [])):
            o = s.out(verb) + (".csv" if verb == "decode" else "")
            s.run(verb, "--config " + name, [verb, log, "-o", o, "--config", cfg] + extra)
    for name, path in (("missing", "/nonexistent/c.yaml"), ("directory", work),
                       ("dev_zero", "/dev/zero"), ("dev_null", "/dev/null")):
        s.run("reconstruct", "--config " + name,
              ["reconstruct", log, "-o", s.out("r"), "--no-report", "--config", path])
    for value in ["x", "=1", "rod..length_m=1", "rod.length_m=abc", "rod.length_m=",
                  "rod.length_m=1\nrod.mass_kg=2", "rod.length_m=-1", "rod=1",
                  "sensors.mocap.max_gap_s=1e10", "decoder.filter=fast",
                  "decoder.bias_samples=1e12", "contact.on_sigma=nan",
                  "rod.length_m=[1,2]", "nosuch.key=1"]:
        s.run("reconstruct", "--set " + value.replace("\n", "\\n"),
              ["reconstruct", log, "-o", s.out("r"), "--no-report", "--set", value])
    # Flags.
    flag_cases = [
        ("simulate", "--duration -1", ["--duration", "-1"]),
        ("simulate", "--duration nan", ["--duration", "nan"]),
        ("simulate", "--duration inf", ["--duration", "inf"]),
        ("simulate", "--duration 1e12", ["--duration", "1e12"]),
        ("simulate", "--seed -1", ["--seed", "-1"]),
        ("simulate", "--seed abc", ["--seed", "abc"]),
        ("simulate", "--set duration_s=-3", ["--set", "duration_s=-3"]),
        ("simulate", "--set config.rod.length_m=0", ["--set", "config.rod.length_m=0"]),
        ("simulate", "--unknown-flag", ["--unknown-flag"]),
    ]
    for verb, case, extra in flag_cases:
        s.run(verb, case, ["simulate", os.path.join(scen, "pool_wall.yaml"), "-o",
                           s.out("s")] + extra)
    for name, text in (("invalid_yaml", "duration_s: [\n"), ("unknown_key", "durashun: 1\n"),
                       ("empty", ""), ("binary", "\x00\xff")):
        sc = os.path.join(work, "scenario_%s.yaml" % name)
        write(sc, text.encode("latin-1"))
        s.run("simulate", "scenario " + name, ["simulate", sc, "-o", s.out("s")])
    s.run("simulate", "scenario missing", ["simulate", "/nonexistent.yaml", "-o", s.out("s")])
    for case, extra in (("--poses foo", ["--poses", "foo"]),
                        ("--patch-radius -1", ["--patch-radius", "-1"]),
                        ("--patch-radius nan", ["--patch-radius", "nan"]),
                        ("--topic-mocap bad", ["--topic-mocap", "no slash"]),
                        ("no -o", None), ("extra positional", ["extra"])):
        args = ["reconstruct", log] + (["-o", s.out("r")] + extra if extra is not None else [])
        s.run("reconstruct", case, args)
    for case, extra in (("--segment -5", ["--segment", "-5"]), ("--segment 0", ["--segment", "0"]),
                        ("--rod-orders 0 0", ["--rod-orders", "0", "0"]),
                        ("--validation 2", ["--validation", "2"]),
                        ("--band-min -1", ["--band-min", "-1"]),
                        ("--method foo", ["--method", "foo"])):
        s.run("identify", case, ["identify", bench, "-o", s.out("i"), "--no-plot"] + extra)
    for case, extra in (("--duration -1", ["--duration", "-1"]), ("--rate 0", ["--rate", "0"]),
                        ("--amplitude nan", ["--amplitude", "nan"]),
                        ("--end-hz 1e9", ["--end-hz", "1e9"]),
                        ("--duration 1e9", ["--duration", "1e9"])):
        s.run("excite", "chirp " + case, ["excite", "chirp", "-o", s.out("e") + ".csv"] + extra)
    s.run("excite", "aprbs no args", ["excite", "aprbs"])
    for case, extra in (("--folds 1", ["--folds", "1"]), ("--effects nosuch", ["--effects", "x"]),
                        ("--model missing.yaml", ["--model", "/nonexistent.yaml"]),
                        ("--min-excess nan", ["--min-excess", "nan"])):
        s.run("diagnose", case, ["diagnose", log, "-o", s.out("g")] + extra)
    # Campaign specs.
    for name, text in (("invalid_yaml", "runs: [\n"), ("unknown_key", "runz: 3\n"),
                       ("empty", ""), ("binary", "\x00\xff\xfe")):
        sp = os.path.join(work, "campaign_%s.yaml" % name)
        write(sp, text.encode("latin-1"))
        s.run("campaign", "spec " + name, ["campaign", "run", sp, "-o", s.out("k")])
    s.run("campaign", "merge missing dir", ["campaign", "merge", "/nonexistent"])
    s.run("campaign", "run --shard 3/2", ["campaign", "run",
                                          os.path.join(ROOT, "data", "campaigns",
                                                       "accuracy.yaml"),
                                          "-o", s.out("k"), "--shard", "3/2"])
    # Bags: truncated, bit flips, fakes; uncompressed, lz4 and bz2.
    bags = {"plain": bag}
    for codec, flag in (("lz4", "--lz4"), ("bz2", "--bz2")):
        d = os.path.join(work, codec)
        os.makedirs(d, exist_ok=True)
        if shutil.which("rosbag") and subprocess.run(
                ["rosbag", "compress", flag, "-q", "--output-dir=" + d, bag],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode == 0:
            bags[codec] = os.path.join(d, os.path.basename(bag))
    for kind, src in bags.items():
        data = read(src)
        variants = {
            "truncated_90": data[:len(data) * 9 // 10],
            "truncated_50": data[:len(data) // 2],
            "truncated_header": data[:100],
            "zero_length": b"",
            "magic_only": data[:13],
        }
        r = random.Random(7)
        for k in range(8):
            a = bytearray(data)
            for _ in range(4):
                a[r.randrange(13, len(a))] ^= 1 << r.randrange(8)
            variants["bitflips_%d" % k] = bytes(a)
        a = bytearray(data)
        a[13:4109] = bytes(4096)
        variants["header_zeroed"] = bytes(a)
        for name, b in variants.items():
            p = os.path.join(work, "bad.bag")
            write(p, b)
            s.run("reconstruct", "bag %s:%s" % (kind, name),
                  ["reconstruct", p, "-o", s.out("r"), "--no-report"])
            s.run("convert", "bag %s:%s" % (kind, name), ["convert", p, s.out("c")])
    fake = os.path.join(work, "fake.bag")
    write(fake, b"#ROSBAG V2.0\nnot really a bag\n")
    s.run("reconstruct", "bag fake", ["reconstruct", fake, "-o", s.out("r"), "--no-report"])
    s.run("convert", "bag fake", ["convert", fake, s.out("c")])
    s.run("convert", "bag is a directory", ["convert", os.path.join(work, "out"), s.out("c")])
    # Unwritable outputs.
    afile = os.path.join(work, "a_file")
    write(afile, b"x")
    for name, o in (("under /proc", "/proc/feeler_out"), ("under a file", afile + "/o"),
                    ("is a file", afile), ("/dev/full", "/dev/full"), ("empty", "")):
        s.run("reconstruct", "-o " + name, ["reconstruct", log, "-o", o, "--no-report"])
        s.run("decode", "-o " + name, ["decode", log, "-o", o])
        s.run("simulate", "-o " + name,
              ["simulate", os.path.join(scen, "pool_wall.yaml"), "-o", o, "--duration", "2"])
        s.run("convert", "-o " + name, ["convert", log, o])
        s.run("excite", "-o " + name, ["excite", "chirp", "-o", o, "--duration", "2"])
    bad = s.table()
    print("\nsweep: %d cases in %.0f s (%s)" % (len(s.results), time.time() - t0, s.feeler))
    if opt.cases:
        with open(opt.cases, "w") as f:
            f.write("verb\tcase\toutcome\trc\tseconds\tlast stderr line\n")
            for r in s.results:
                f.write("%s\t%s\t%s\t%s\t%.2f\t%s\n" % r)
    if not opt.keep and opt.work is None:
        shutil.rmtree(work, ignore_errors=True)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
