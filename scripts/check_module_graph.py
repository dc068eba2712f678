#!/usr/bin/env python3
"""Checks the module include graph against the README's table.

Every `#include "feeler/<module>/…"` (and src-private `"<module>/…"`) in
include/feeler/<module>/ and src/<module>/ is an edge from the file's module to
the included one. An edge the README's "Module graph" table does not allow
fails, naming file and line. Public headers (include/feeler/) may include only
the standard library, Eigen and feeler headers: heavy third-party headers
(Ceres, PCL, OctoMap, yaml-cpp, nlohmann-json, ROS) stay in src/.

Usage: check_module_graph.py [--root DIR] [--plant FILE:MODULE]
  --plant adds a fake include of MODULE (or of <header>) to FILE, to see the
  check fail.
Exit 0 when the graph is allowed, 1 otherwise, 2 on a bad table.
"""
import argparse
import os
import re
import sys

INCLUDE = re.compile(r'^\s*#\s*include\s+([<"])([^>"]+)[>"]')
# Standard headers have no extension and no directory, except these.
PUBLIC_SYSTEM_OK = re.compile(r"^(Eigen/[A-Za-z]+|[a-z_]+(\.h)?)$")
PUBLIC_SYSTEM_BAD = ("ceres", "pcl", "octomap", "yaml-cpp", "nlohmann", "ros", "boost")


def read_table(readme):
    """The rows `| module | may include |` under '## Module graph'."""
    allowed, in_section = {}, False
    with open(readme, encoding="utf-8") as f:
        for line in f:
            if line.startswith("## "):
                in_section = line.strip() == "## Module graph"
                continue
            if not in_section or not line.startswith("|"):
                continue
            cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
            if len(cells) < 2 or cells[0] in ("module", "") or set(cells[0]) <= set("-: "):
                continue
            deps = [d.strip().strip("`") for d in cells[1].split(",")]
            allowed[cells[0]] = {d for d in deps if d and d not in ("—", "-")}
    return allowed


def sources(root):
    for base, module_of in (("include/feeler", 0), ("src", 0)):
        top = os.path.join(root, base)
        if not os.path.isdir(top):
            continue
        for module in sorted(os.listdir(top)):
            d = os.path.join(top, module)
            if not os.path.isdir(d):
                continue
            for dirpath, _, files in os.walk(d):
                for name in sorted(files):
                    if name.endswith((".h", ".cc")):
                        yield module, os.path.join(dirpath, name), base == "include/feeler"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", default=os.path.join(os.path.dirname(__file__), ".."))
    ap.add_argument("--plant", action="append", default=[])
    args = ap.parse_args()
    root = os.path.abspath(args.root)
    allowed = read_table(os.path.join(root, "README.md"))
    if not allowed:
        print("module graph: no '## Module graph' table in README.md", file=sys.stderr)
        return 2
    planted = {}
    for p in args.plant:
        f, _, m = p.rpartition(":")
        planted.setdefault(os.path.abspath(os.path.join(root, f)), []).append(m)

    errors, edges = [], 0
    seen_modules = set()
    for module, path, public in sources(root):
        seen_modules.add(module)
        rel = os.path.relpath(path, root)
        with open(path, encoding="utf-8") as f:
            lines = [(i + 1, l) for i, l in enumerate(f)]
        for m in planted.get(path, []):
            fake = "#include %s\n" % m if m.startswith("<") else \
                '#include "feeler/%s/planted.h"\n' % m
            lines.append((len(lines) + 1, fake))
        for lineno, line in lines:
            match = INCLUDE.match(line)
            if not match:
                continue
            kind, inc = match.groups()
            if kind == "<":
                if public and (not PUBLIC_SYSTEM_OK.match(inc) or
                               inc.split("/")[0].split(".")[0] in PUBLIC_SYSTEM_BAD):
                    errors.append("%s:%d: public header includes <%s>: third-party "
                                  "headers other than Eigen stay in src/" % (rel, lineno, inc))
                continue
            parts = inc.split("/")
            if parts[0] == "feeler" and len(parts) > 2:
                target = parts[1]
            elif len(parts) > 1 and not public:
                target = parts[0]  # src-private header of a module
            else:
                continue  # same folder
            if public and parts[0] != "feeler":
                errors.append("%s:%d: public header includes the src-private \"%s\""
                              % (rel, lineno, inc))
                continue
            if target == module:
                continue
            edges += 1
            if module not in allowed:
                errors.append("%s:%d: module '%s' is not in the README's module graph"
                              % (rel, lineno, module))
            elif target not in allowed[module]:
                errors.append("%s:%d: %s may not include %s (\"%s\"); the README's module "
                              "graph allows %s" % (rel, lineno, module, target, inc,
                                                    ", ".join(sorted(allowed[module])) or
                                                    "nothing"))
    for m in sorted(set(allowed) - seen_modules):
        pass  # a planned module without files yet is fine
    for e in errors:
        print("module graph: " + e)
    if errors:
        print("module graph: %d disallowed include(s)" % len(errors))
        return 1
    print("module graph: %d cross-module includes, all allowed" % edges)
    return 0


if __name__ == "__main__":
    sys.exit(main())
