#!/usr/bin/env python3
"""Two smc-render binaries on the same settings over K seeds: the image means' difference (z)
and the ratio of their per-pixel variances across seeds (after/before). For changes that
should not alter the estimator's distribution (docs/results.md, "The vertex distribution:
before and after").

usage: compare_renders.py BEFORE AFTER K -- smc-render arguments...
"""
import array
import math
import os
import subprocess
import sys
import tempfile


def read_pfm(path):
    with open(path, "rb") as f:
        if f.readline().strip() != b"PF":
            raise ValueError(path + ": not an RGB PFM")
        f.readline()
        scale = float(f.readline())
        a = array.array("f")
        a.frombytes(f.read())
        if scale > 0:
            a.byteswap()
        return a


def seeds(binary, args, k, tmp, tag):
    threads = "1" if "immediate" in args else "2"
    images = []
    for i in range(k):
        out = os.path.join(tmp, f"{tag}_{i}.pfm")
        cmd = [binary] + args + ["--seed", str(100 + i), "--threads", threads, "--quiet",
                                 "--output", out]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        images.append(read_pfm(out))
        print(f"\r{tag}: {i + 1}/{k}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    n = len(images[0])
    mean = [sum(im[j] for im in images) / k for j in range(n)]
    var = [sum((im[j] - mean[j]) ** 2 for im in images) / (k - 1) for j in range(n)]
    return mean, var


def main():
    if len(sys.argv) < 5 or sys.argv[4] != "--":
        sys.exit(__doc__)
    before, after, k, args = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[5:]
    with tempfile.TemporaryDirectory() as tmp:
        mb, vb = seeds(before, args, k, tmp, "before")
        ma, va = seeds(after, args, k, tmp, "after")
    n = len(mb)
    se = math.sqrt(sum(vb[j] / k + va[j] / k for j in range(n))) / n
    z = (sum(ma) - sum(mb)) / n / se if se > 0 else 0.0
    ratio = sum(va) / sum(vb) if sum(vb) > 0 else float("nan")
    print(f"{' '.join(args)}: mean before {sum(mb) / n:.6f} after {sum(ma) / n:.6f} z {z:+.2f}; "
          f"per-pixel variance after/before {ratio:.3f} ({k} seeds)")


if __name__ == "__main__":
    main()
