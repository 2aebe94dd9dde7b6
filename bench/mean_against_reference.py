#!/usr/bin/env python3
"""One smc-render run against a reference: the difference of the image means in units of
their combined standard error (the run's own, over its passes, and the reference's, from its
per-pixel standard errors). An unbiased estimator stays within a few σ (docs/results.md,
"Anisotropy: the harmonic control variate").

usage: mean_against_reference.py SMC_RENDER REF.pfm -- smc-render arguments...
(REF_stderr.pfm beside REF.pfm)
"""
import math
import os
import re
import subprocess
import sys
import tempfile

from compare_renders import read_pfm


def main():
    if len(sys.argv) < 4 or sys.argv[3] != "--":
        sys.exit(__doc__)
    binary, ref, args = sys.argv[1], sys.argv[2], sys.argv[4:]
    r = read_pfm(ref)
    rs = read_pfm(ref.replace(".pfm", "_stderr.pfm"))
    n = len(r)
    ref_mean = sum(r) / n
    ref_se = math.sqrt(sum(x * x for x in rs)) / n
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run.pfm")
        p = subprocess.run([binary] + args + ["--quiet", "--output", out], check=True,
                           capture_output=True, text=True)
    m = re.search(r"image mean ([-+0-9.e]+) \+- ([-+0-9.e]+)", p.stdout + p.stderr)
    if not m:
        sys.exit("no 'image mean' line in smc-render's output")
    mean, se = float(m.group(1)), float(m.group(2))
    z = (mean - ref_mean) / math.sqrt(se * se + ref_se * ref_se)
    print(f"{' '.join(args)}: mean {mean:.6f} +- {se:.2e}, reference {ref_mean:.6f} +- "
          f"{ref_se:.2e}, z {z:+.2f}")


if __name__ == "__main__":
    main()
