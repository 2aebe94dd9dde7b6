#!/usr/bin/python3
"""Plots and tables for the Figure 3 study (bench/figure3.cpp output).

  bench/figure3_report.py docs/data/figure3.csv docs/img > docs/data/figure3_tables.md

Writes <img>/figure3_<estimator>.png (RMSE and efficiency against spp, log-log, one panel
per albedo, like the paper's Figure 3) and prints Markdown tables: fitted slopes, and at the
largest common spp the RMSE, the speed-up over plain free-flight MC at equal error (the
efficiency ratio), the sample ratio at equal error, the cost per sample relative to the
estimator's own mc, and the largest importance weight seen."""
import csv
import math
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

STRATEGIES = ["mc", "is0_cv1", "is0_cv2", "is1_cv0", "is1_cv1", "is1_cv2"]
ESTIMATORS = ["free-flight", "ray-march", "ray-cv"]


def slope(points, n_min=4):
    pts = [(math.log(n), -math.log(e)) for n, e in points if n >= n_min and e > 0]
    if len(pts) < 2:
        return float("nan")
    k = len(pts)
    sx = sum(p[0] for p in pts)
    sy = sum(p[1] for p in pts)
    sxx = sum(p[0] ** 2 for p in pts)
    sxy = sum(p[0] * p[1] for p in pts)
    return (k * sxy - sx * sy) / (k * sxx - sx * sx)


def main():
    path, img_dir = sys.argv[1], sys.argv[2]
    rows = list(csv.DictReader(open(path)))
    data = defaultdict(list)  # (albedo, estimator, strategy) -> rows
    for r in rows:
        key = (float(r["albedo"]), r["estimator"], r["strategy"])
        data[key].append({k: (float(v) if k not in ("estimator", "strategy", "learning") else v) for k, v in r.items()})
    albedos = sorted({k[0] for k in data}, reverse=True)
    for est in ESTIMATORS:
        if not any(k[1] == est for k in data):
            continue
        fig, axes = plt.subplots(2, len(albedos), figsize=(4.3 * len(albedos), 6.4), squeeze=False)
        for col, a in enumerate(albedos):
            for s in STRATEGIES:
                d = data.get((a, est, s))
                if not d:
                    continue
                style = "-" if "cv2" in s else ("--" if "cv1" in s else ":")
                n = [r["spp"] for r in d]
                axes[0][col].loglog(n, [r["rmse"] for r in d], style, marker="o", ms=3, label=s)
                axes[1][col].loglog(n, [r["efficiency"] for r in d], style, marker="o", ms=3, label=s)
            mc = data.get((a, "free-flight", "mc"))
            if mc and est != "free-flight":
                axes[0][col].loglog([r["spp"] for r in mc], [r["rmse"] for r in mc], color="grey", lw=0.8,
                                    label="free-flight mc")
                axes[1][col].loglog([r["spp"] for r in mc], [r["efficiency"] for r in mc], color="grey", lw=0.8,
                                    label="free-flight mc")
            axes[0][col].set_title(f"{est}, albedo {a:g}")
            axes[1][col].set_xlabel("samples per pixel")
            axes[0][col].set_ylabel("RMSE")
            axes[1][col].set_ylabel("efficiency 1/(MSE s)")
            for r in (0, 1):
                axes[r][col].grid(True, which="both", alpha=0.3)
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(f"{img_dir}/figure3_{est}.png", dpi=100)
        plt.close(fig)

    print("### Fitted order of convergence (slope of -log RMSE against log spp, spp >= 4)\n")
    print("| albedo | estimator | " + " | ".join(STRATEGIES) + " |")
    print("|---|---|" + "---|" * len(STRATEGIES))
    for a in albedos:
        for est in ESTIMATORS:
            cells = []
            for s in STRATEGIES:
                d = data.get((a, est, s))
                cells.append(f"{slope([(r['spp'], r['rmse']) for r in d]):.2f}" if d else "")
            if any(cells):
                print(f"| {a:g} | {est} | " + " | ".join(cells) + " |")

    print("\n### At the largest spp reached: error, equal-error speed-up and cost\n")
    print("Speed-up = efficiency / efficiency of free-flight mc at its largest spp (equal error, "
          "time); samples = how many more samples free-flight mc needs for the same MSE; cost = "
          "seconds per sample relative to the same estimator's mc.\n")
    print("| albedo | estimator | strategy | spp | RMSE | speed-up (time) | samples | cost/sample | max weight |")
    print("|---|---|---|---|---|---|---|---|---|")
    for a in albedos:
        ref = data.get((a, "free-flight", "mc"))
        if not ref:
            continue
        ref_last = ref[-1]
        for est in ESTIMATORS:
            own = data.get((a, est, "mc"))
            for s in STRATEGIES:
                d = data.get((a, est, s))
                if not d:
                    continue
                last = d[-1]
                speed = last["efficiency"] / ref_last["efficiency"] if ref_last["efficiency"] > 0 else float("nan")
                # MC's MSE falls like 1/N: N_mc = N_ref · MSE_ref / MSE_x
                samples = ref_last["spp"] * ref_last["mse"] / last["mse"] / last["spp"] if last["mse"] > 0 else float("inf")
                cost = float("nan")
                if own:
                    o = own[-1]
                    cost = (last["seconds"] / last["spp"]) / (o["seconds"] / o["spp"])
                print(f"| {a:g} | {est} | {s} | {int(last['spp'])} | {last['rmse']:.2e} | {speed:.1f}x | "
                      f"{samples:.1f}x | {cost:.2f} | {last['max_weight']:.0f} |")


if __name__ == "__main__":
    main()
