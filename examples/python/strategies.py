"""Every strategy of the paper (section 5) on an analytic radiance field: each one's estimates
are unbiased while the cache learns, and their variance falls as it does.

The field is a sky with a sun, L(x, w) = c (1 + x_z / 2) (a + b max(0, w.d)^8), seen through a
phase function at vertices spread over the cube with w_o fixed, so the in-scatter integral has
one exact value up to the factor (1 + x_z / 2), computed here by quadrature on the equal-area
map. The cache learns in stages (staged recorder, merge): stage k's estimates use the cache of
stages < k. Writes strategies.png (variance per stage, every strategy) and prints, per
strategy, the mean error's z-score and the variance against plain Monte Carlo.

    PYTHONPATH=build/release/examples/python python3 examples/python/strategies.py
"""
import argparse
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import smc  # noqa: E402

SUN = np.array([0.48, 0.36, 0.8], np.float32)
SUN /= np.linalg.norm(SUN)
COLOUR = np.array([1.0, 0.8, 0.6], np.float32)
WO = np.array([0.0, 0.0, 1.0], np.float32)


def sky(w):
    """a + b max(0, w.d)^8 per direction (..., 3) -> (...)."""
    c = np.maximum(0.0, w @ SUN)
    return np.float32(0.2) + np.float32(8.0) * (c * c) ** 4


def field(x, w):
    return ((1.0 + 0.5 * x[..., 2]) * sky(w))[..., None] * COLOUR


def exact_integral(phase, res=1024):
    """The integral of sky(w) Phi(w_o, w) over the sphere: the mean over an equal-area
    (s, t) raster times 4 pi."""
    s, t = np.meshgrid((np.arange(2 * res) + 0.5) / (2 * res), (np.arange(res) + 0.5) / res)
    w = smc.st_to_direction(np.stack([s, t], -1).astype(np.float32)).reshape(-1, 3)
    wo = np.broadcast_to(WO, w.shape)
    return 4.0 * math.pi * np.mean(sky(w).astype(np.float64) * phase.eval(wo, w))


def run(strategy, phase, stages, n, seed, policy, phase_aware):
    cache = smc.RadianceCache(threshold=64.0, policy=policy, harmonics=phase_aware)
    est = smc.InscatterEstimator(cache, strategy, phase_aware=phase_aware)
    rec = smc.StagedRecorder(cache)
    errors, variances = [], []
    exact = exact_integral(phase)
    for k in range(stages):
        x = smc.uniform((n, 3), seed, 2 * k) * np.float32(2.0) - np.float32(1.0)
        u = smc.uniform((n, 3), seed, 2 * k + 1)
        b = est.begin(x, np.broadcast_to(WO, x.shape), phase, u)
        estimates = est.finish(b, field(x, b.direction), rec)
        truth = ((1.0 + 0.5 * x[:, 2].astype(np.float64)) * exact)[:, None] * COLOUR
        e = estimates.astype(np.float64) - truth
        errors.append(e)
        variances.append(e.var(axis=0).mean())
        smc.merge_stage(cache, [rec])
    return np.concatenate(errors), np.array(variances), cache.stats()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stages", type=int, default=10)
    ap.add_argument("--vertices", type=int, default=20000, help="per stage")
    ap.add_argument("--g", type=float, default=0.0, help="Henyey-Greenstein g (0: isotropic)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--policy", action="store_true", help="let leaves learn their vertex policy")
    ap.add_argument("--phase-aware", action="store_true",
                    help="the harmonic control variate that follows Phi (docs/method.md)")
    ap.add_argument("--out", default="strategies.png")
    a = ap.parse_args()
    phase = smc.Phase.henyey_greenstein(a.g) if a.g != 0.0 else smc.Phase.isotropic()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    results = {}
    print(f"{'strategy':9} {'z of the mean error':>20} {'variance, last stage':>22} "
          f"{'MC / it':>9}  leaves")
    for strategy in smc.STRATEGIES:
        err, var, stats = run(strategy, phase, a.stages, a.vertices, a.seed, a.policy,
                              a.phase_aware)
        z = err.mean(axis=0) / np.sqrt(err.var(axis=0, ddof=1) / len(err))
        results[strategy] = (z, var)
        ratio = results["is0_cv0"][1][-1] / var[-1]
        zs = " ".join(f"{v:+.2f}" for v in z)
        print(f"{strategy:9} {zs:>20} {var[-1]:22.4g} {ratio:9.2f}  {stats['leaves']}")
        ax.semilogy(np.arange(a.stages), var, marker="o", ms=3, label=strategy)
    ax.set_xlabel("stage (the cache learned from the stages before)")
    ax.set_ylabel("variance of one vertex's estimate")
    name = f"HG g = {a.g}" if a.g else "isotropic"
    ax.set_title(f"The paper's strategies, a sky with a sun ({name})")
    ax.legend(ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")
    z = np.array([z for z, _ in results.values()])
    if not np.all(np.abs(z) < 5.7):  # |z| >= 5.7 (or NaN): p < 1e-8 for a correct estimator
        raise SystemExit(f"a strategy's mean error is not within 5.7 standard errors of 0:\n{z}")


if __name__ == "__main__":
    main()
