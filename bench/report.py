#!/usr/bin/env python3
"""Turns Google Benchmark JSON into a Markdown table: one row per benchmark family, one
column per argument (cells), CPU time in ns. Optional --ratio A/B columns divide two
arguments' times within each row (e.g. 131072/32 for the log N growth)."""
import argparse
import json
import re
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("json")
    ap.add_argument("--filter", default="", help="regex on the family name")
    ap.add_argument("--ratio", action="append", default=[], help="A/B: t(arg A) / t(arg B)")
    args = ap.parse_args()
    with open(args.json) as f:
        data = json.load(f)
    rows, cols = {}, []
    for b in data["benchmarks"]:
        if b.get("run_type") == "aggregate" and b.get("aggregate_name") != "median":
            continue
        name = b.get("run_name", b["name"])
        family, _, arg = name.rpartition("/")
        if not family or not re.search(args.filter, family):
            continue
        arg = int(arg)
        scale = {"ns": 1.0, "us": 1e3, "ms": 1e6, "s": 1e9}[b.get("time_unit", "ns")]
        rows.setdefault(family, {})[arg] = b["cpu_time"] * scale
        if arg not in cols:
            cols.append(arg)
    cols.sort()
    head = ["benchmark"] + [str(c) for c in cols] + [f"t({r})" for r in args.ratio]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for family, times in rows.items():
        cells = [f"`{family}`"]
        for c in cols:
            t = times.get(c)
            cells.append("" if t is None else (f"{t:.1f}" if t < 1e4 else f"{t / 1e3:.0f} µs"))
        for r in args.ratio:
            a, b = (int(x) for x in r.split("/"))
            cells.append(f"{times[a] / times[b]:.2f}" if a in times and b in times else "")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    sys.exit(main())
