"""The components alone from Python: the direction maps, the partial-sum tree, one leaf's
directional cache. Statistical checks use fixed seeds and the thresholds of stats.py."""
import math

import numpy as np
import pytest

import smc
from stats import Z, chi2_threshold


def uniform_sphere(rng, n):
    z = 1.0 - 2.0 * rng.random(n)
    phi = 2.0 * math.pi * rng.random(n)
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1).astype(np.float32)


def test_direction_maps_round_trip_and_keep_shapes():
    rng = np.random.default_rng(1)
    w = uniform_sphere(rng, 100000)
    st = smc.direction_to_st(w)
    assert st.shape == (100000, 2) and st.dtype == np.float32
    assert np.all((st >= 0.0) & (st <= 1.0))
    back = smc.st_to_direction(st)
    assert back.shape == w.shape
    # within 2e-5: t = (1 - z)/2 keeps 1 - t only to float precision next to the south pole
    # (z < -0.9999: errors up to about 1e-5; elsewhere about 1e-7)
    assert np.max(np.abs(back - w)) <= 2e-5
    # leading axes are kept; a single direction works too
    assert smc.direction_to_st(w.reshape(10, 10000, 3)).shape == (10, 10000, 2)
    assert smc.st_to_direction(np.array([0.25, 0.5], dtype=np.float32)).shape == (3,)
    # zero and NaN directions map to (0, 0.5) (documented, never out of range)
    bad = smc.direction_to_st(np.array([[0, 0, 0], [np.nan, 0, 1]], dtype=np.float32))
    assert np.all(bad == np.array([[0.0, 0.5], [0.0, 0.5]], dtype=np.float32))
    with pytest.raises(ValueError):
        smc.direction_to_st(np.zeros((4, 2), dtype=np.float32))


def test_tree_samples_follow_the_values_chi2():
    rng = np.random.default_rng(2)
    n = 333
    values = (rng.random(n) + 0.01) ** 3
    values[::5] = 0.0  # exact zeros are never drawn
    t = smc.PartialSumTree(n)
    t.set(np.arange(n, dtype=np.uint32), values.astype(np.float32))
    assert t.size == n
    p = t.probability(np.arange(n, dtype=np.uint32))
    assert abs(float(np.sum(p, dtype=np.float64)) - 1.0) <= 1e-5
    assert np.all(p[::5] == 0.0) and np.all(p[values > 0] > 0.0)
    draws = 2_000_000
    leaves, probs = t.sample(rng.random(draws, dtype=np.float32))
    # each draw reports the probability probability() gives its leaf, bit for bit
    assert np.array_equal(probs, p[leaves])
    counts = np.bincount(leaves, minlength=n)
    assert np.all(counts[::5] == 0)
    expected = draws * p.astype(np.float64)
    used = expected > 0
    chi2 = float(np.sum((counts[used] - expected[used]) ** 2 / expected[used]))
    assert chi2 <= chi2_threshold(int(np.sum(used)) - 1)


def test_tree_batched_set_is_the_same_tree_as_sets_one_by_one():
    rng = np.random.default_rng(3)
    n = 1000
    a, b = smc.PartialSumTree(n), smc.PartialSumTree(n)
    for _ in range(50):
        idx = rng.integers(0, n, 40).astype(np.uint32)
        val = np.ldexp(rng.random(40), -rng.integers(0, 40, 40)).astype(np.float32)
        a.set(idx, val)
        for i, v in zip(idx, val):
            b.set(np.array([i], dtype=np.uint32), np.array([v], dtype=np.float32))
        assert a.total == b.total
    everything = np.arange(n, dtype=np.uint32)
    assert np.array_equal(a.probability(everything), b.probability(everything))
    assert np.array_equal(a.values(), b.values())


def test_tree_rejects_bad_input_with_the_library_messages():
    t = smc.PartialSumTree(4)
    with pytest.raises(ValueError, match="finite and >= 0"):
        t.set(np.array([0], dtype=np.uint32), np.array([-1.0], dtype=np.float32))
    with pytest.raises(ValueError, match="finite and >= 0"):
        t.set(np.array([0], dtype=np.uint32), np.array([np.nan], dtype=np.float32))
    with pytest.raises(IndexError):
        t.set(np.array([4], dtype=np.uint32), np.array([1.0], dtype=np.float32))
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        t.sample(np.array([1.0], dtype=np.float32))
    with pytest.raises(ValueError):
        smc.PartialSumTree(0)
    # total 0: uniform over the leaves
    leaves, probs = t.sample(np.array([0.0, 0.3, 0.99], dtype=np.float32))
    assert list(leaves) == [0, 1, 3] and np.all(probs == 0.25)


def test_directional_cache_learns_and_its_samples_follow_its_pdf():
    rng = np.random.default_rng(4)
    c = smc.DirectionalCache(16, 8)
    assert c.shape == (16, 8) and c.cells == 128
    # a lobe of radiance around +z, recorded from uniform directions
    w = uniform_sphere(rng, 200000)
    L = np.repeat((np.maximum(w[:, 2:3], 0.0) ** 4 + 0.05), 3, axis=1).astype(np.float32)
    assert c.record(w, L) == len(w)
    assert not c.uses_uniform_pdf
    assert int(c.counters().sum()) == len(w)
    # E[1/p] over its own samples is the sphere's area, 4 pi (z-test)
    u = rng.random((400000, 3), dtype=np.float32)
    dirs, pdf, cell = c.sample(u)
    assert dirs.shape == (400000, 3) and pdf.shape == (400000,) and cell.shape == (400000,)
    inv = 1.0 / pdf.astype(np.float64)
    se = inv.std(ddof=1) / math.sqrt(len(inv))
    assert abs(inv.mean() - 4.0 * math.pi) <= Z * se
    # pdf() at a sampled direction is the density it was drawn with (a cell border apart)
    again = c.pdf(dirs)
    assert np.mean(np.abs(again - pdf) <= 1e-4 * pdf) >= 0.999
    # more samples where the radiance is: the lobe's hemisphere
    assert np.mean(dirs[:, 2] > 0.0) > 0.6
    g = c.radiance(np.array([[0, 0, 1], [0, 0, -1]], dtype=np.float32))
    assert g[0, 0] > g[1, 0]
    assert c.coefficients().shape == (8, 16, 3) and c.pdf_coefficients().shape == (8, 16)


def test_directional_cache_counts_bad_records_and_keeps_its_state():
    c = smc.DirectionalCache(4, 2)
    w = np.array([[0, 0, 1], [0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    L = np.array([[1, 1, 1], [1, 1, 1], [np.inf, 0, 0], [-0.5, 0.2, 0.1]], dtype=np.float32)
    # a zero direction and an infinite radiance are rejected; negative finite radiance is not
    assert c.record(w, L) == 2
    assert c.rejected_records == 2
    assert np.all(np.isfinite(c.coefficients()))
    with pytest.raises(ValueError):
        c.record(w, L[:3])
    with pytest.raises(ValueError):
        smc.DirectionalCache(0, 1)
    with pytest.raises(ValueError):
        c.radiance(w, order="cubic")
