#!/usr/bin/python3
"""Log-log plots from a CSV with a header: one panel per value of --panel, one line per
value of --series, --x against --y. Uses Debian's python3-matplotlib.

  bench/plot_loglog.py convergence.csv out.png --panel field --series strategy --x n --y rmse
"""
import argparse
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("csv")
    ap.add_argument("png")
    ap.add_argument("--panel", required=True)
    ap.add_argument("--series", required=True)
    ap.add_argument("--x", required=True)
    ap.add_argument("--y", required=True, action="append", help="one row of panels per --y")
    ap.add_argument("--title", default="")
    args = ap.parse_args()
    rows = list(csv.DictReader(open(args.csv)))
    panels = list(dict.fromkeys(r[args.panel] for r in rows))
    series = list(dict.fromkeys(r[args.series] for r in rows))
    fig, axes = plt.subplots(len(args.y), len(panels), figsize=(4.2 * len(panels), 3.4 * len(args.y)),
                             squeeze=False)
    for row, y in enumerate(args.y):
        for col, p in enumerate(panels):
            ax = axes[row][col]
            for s in series:
                pts = [(float(r[args.x]), float(r[y])) for r in rows
                       if r[args.panel] == p and r[args.series] == s and r[y] not in ("", "nan")]
                if not pts:
                    continue
                pts.sort()
                style = "-" if "cv2" in s or s.endswith("smc") else ("--" if "cv1" in s else ":")
                ax.loglog([a for a, _ in pts], [b for _, b in pts], style, marker="o", ms=3, label=s)
            ax.set_title(f"{args.panel} = {p}")
            ax.set_xlabel(args.x)
            ax.set_ylabel(y)
            ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.png, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())
