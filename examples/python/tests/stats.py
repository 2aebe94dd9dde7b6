"""The statistical thresholds of the Python tests. The suite makes about 40 z- and chi-square
tests per run; each threshold has a two-sided tail below 2e-8, so a correct implementation fails
a run less than once in a million (with fixed seeds: a seed that fails is that rare)."""
import math

import numpy as np

Z = 5.7  # two-sided p = 1.2e-8


def z_of(samples, exact):
    """The z-score of the mean of samples (n, ...) against exact, per component; NaN samples
    give NaN (which no |z| < Z check passes)."""
    n = samples.shape[0]
    err = samples.mean(axis=0) - exact
    sd = np.sqrt(samples.var(axis=0, ddof=1) / n)
    # constant samples (an isotropic density): only float rounding may separate them
    exact_ok = np.abs(err) <= 1e-6 * np.abs(exact)
    return np.where(sd > 0, err / np.where(sd > 0, sd, 1.0),
                    np.where(exact_ok, 0.0, np.where(np.isnan(err), np.nan, np.inf)))


def chi2_threshold(dof):
    """The chi-square quantile at p = 1e-8 (Wilson-Hilferty from the normal one, z = 5.61)."""
    z = 5.61
    return dof * (1.0 - 2.0 / (9.0 * dof) + z * math.sqrt(2.0 / (9.0 * dof))) ** 3
