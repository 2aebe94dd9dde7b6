#!/usr/bin/env python3
"""Per-sample variance of smc-render settings: K seeds of a fixed-spp render per setting, the
per-pixel variance across seeds (mean over pixels), and each setting's ratio to the first one
(first/this: > 1 is better). Fixed spp, so no pilot; the machine's noise does not enter.
(docs/results.md, "Safe by default").

usage: seed_variance.py SMC_RENDER "SCENE ARGS" SPP K "SETTING ARGS" ["SETTING ARGS" ...]
  e.g. seed_variance.py build/release/examples/smc-render "--scene window" 128 40 \\
           "--policy off" "--policy-uses beta" ""
"""
import os
import subprocess
import sys
import tempfile
import time

from compare_renders import read_pfm  # the same PFM reader


def main():
    if len(sys.argv) < 6:
        sys.exit(__doc__)
    binary, scene, spp, k = sys.argv[1], sys.argv[2].split(), sys.argv[3], int(sys.argv[4])
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "seed.pfm")
        for setting in sys.argv[5:]:
            images, seconds = [], 0.0
            for i in range(k):
                cmd = [binary] + scene + ["--width", "32", "--height", "32", "--spp", spp,
                                          "--threads", "2", "--seed", str(200 + i), "--quiet",
                                          "--output", out] + setting.split()
                start = time.time()
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
                seconds += time.time() - start
                images.append(read_pfm(out))
                print(f"\r{setting or 'defaults'}: {i + 1}/{k}", end="", file=sys.stderr,
                      flush=True)
            print(file=sys.stderr)
            n = len(images[0])
            var = 0.0
            for p in range(n):
                xs = [im[p] for im in images]
                m = sum(xs) / k
                var += sum((x - m) ** 2 for x in xs) / (k - 1)
            var /= n
            base = var if base is None else base
            print(f"{setting or 'defaults':45s} variance {var:.4e}  first/this {base / var:.3f}"
                  f"  {seconds / k:.2f} s per render", flush=True)


if __name__ == "__main__":
    main()
