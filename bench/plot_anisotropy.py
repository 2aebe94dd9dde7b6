#!/usr/bin/python3
"""The anisotropy sweep (docs/results.md, "Anisotropy"): smc-equal-time CSVs, one per
Henyey-Greenstein g, into a table (stdout, Markdown) and a plot of each configuration's MSE
ratio against the first configuration (plain MC) at equal time, and of its per-sample gain.
Uses Debian's python3-matplotlib.

  bench/plot_anisotropy.py [--title TEXT] out.png 0:testbed_g0.csv 0.1:testbed_g0.1.csv ...

A configuration missing from some CSV is left out of that g's row and point.
"""
import csv
import sys
from collections import OrderedDict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def summary(path):
    """Per configuration (in file order): mean MSE, spp and cost over its runs."""
    runs = OrderedDict()
    for r in csv.DictReader(open(path)):
        runs.setdefault(r["name"], []).append(r)
    out = OrderedDict()
    for name, rs in runs.items():
        n = len(rs)
        out[name] = {
            "mse": sum(float(r["mse"]) for r in rs) / n,
            "spp": sum(float(r["spp"]) for r in rs) / n,
        }
    base = next(iter(out.values()))
    for s in out.values():
        s["ratio"] = base["mse"] / s["mse"]
        # MSE·spp is the variance per sample: the baseline's over this one's
        s["per_sample"] = (base["mse"] * base["spp"]) / (s["mse"] * s["spp"])
        s["cost"] = base["spp"] / s["spp"]
    return out


def main():
    args = sys.argv[1:]
    title = "testbed (albedo 0.8), 64 x 64, 15 s per run, 2 threads, 2 runs"
    if args and args[0] == "--title":
        title, args = args[1], args[2:]
    png, specs = args[0], args[1:]
    data = OrderedDict()
    for spec in specs:
        g, path = spec.split(":", 1)
        data[float(g)] = summary(path)
    names = []
    for d in data.values():
        names += [n for n in d if n not in names]
    print("| g | " + " | ".join(names[1:]) + " |")
    print("|---|" + "---|" * (len(names) - 1))
    for g, d in sorted(data.items()):
        cells = ["%.3gx (%.3gx/sample, cost %.1fx)" % (d[n]["ratio"], d[n]["per_sample"], d[n]["cost"])
                 if n in d else "—" for n in names[1:]]
        print("| %g | " % g + " | ".join(cells) + " |")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for n in names[1:]:
        gs = sorted(g for g in data if n in data[g])
        axes[0].plot(gs, [data[g][n]["ratio"] for g in gs], marker="o", label=n)
        axes[1].plot(gs, [data[g][n]["per_sample"] for g in gs], marker="o", label=n)
    for ax, heading in zip(axes, ["MSE ratio vs plain MC at equal time", "per-sample gain vs plain MC"]):
        ax.set_yscale("log")
        ax.axhline(1.0, color="grey", lw=0.8)
        ax.set_xlabel("Henyey-Greenstein g")
        ax.set_title(heading)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(png, dpi=110)


if __name__ == "__main__":
    main()
