#!/usr/bin/env python3
"""A markdown table of smc-equal-time CSVs (--csv): per file (one scene), each configuration's
MSE ratio against the first one at equal time (its MSE averaged over the runs), the best of
the others, and a named configuration against plain MC and against that best
(docs/results.md, "Safe by default").

usage: ratio_table.py --subject defaults FILE.csv [FILE.csv ...]
"""
import csv
import os
import sys


def ratios(path):
    mse, order = {}, []
    with open(path) as f:
        for row in csv.DictReader(f):
            name = row["name"]
            if name not in mse:
                mse[name] = []
                order.append(name)
            mse[name].append(float(row["mse"]))
    mean = {n: sum(v) / len(v) for n, v in mse.items()}
    base = mean[order[0]]
    return order, {n: base / mean[n] for n in order}


def main():
    args = sys.argv[1:]
    if len(args) < 3 or args[0] != "--subject":
        sys.exit(__doc__)
    subject, files = args[1], args[2:]
    order, _ = ratios(files[0])
    others = [n for n in order[1:] if n != subject]
    print("| scene | " + " | ".join([subject] + others) + f" | best fixed | {subject}/best |")
    print("|---|" + "---|" * (len(others) + 3))
    for path in files:
        names, r = ratios(path)
        best_name = max((n for n in names if n != subject), key=lambda n: r[n])
        cells = [f"{r[subject]:.2f}×"] + [f"{r[n]:.2f}×" if n in r else "—" for n in others]
        scene = os.path.splitext(os.path.basename(path))[0]
        print(f"| {scene} | " + " | ".join(cells) +
              f" | {best_name} | {r[subject] / r[best_name]:.2f} |")


if __name__ == "__main__":
    main()
