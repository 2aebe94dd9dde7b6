"""The radiance cache from Python: configuration errors, immediate learning with refinement,
a leaf's directional cache as data, save and load (round trip, corrupt files)."""
import numpy as np
import pytest

import smc


def lobe_records(rng, n):
    x = (rng.random((n, 3)) * 2.0 - 1.0).astype(np.float32)
    w = rng.normal(size=(n, 3)).astype(np.float32)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    L = np.repeat(np.maximum(w[:, 2:3], 0.0) ** 2 + 0.1 * (x[:, 0:1] + 1.0), 3, axis=1)
    return x, w, L.astype(np.float32)


def test_a_bad_configuration_raises_with_the_field_named():
    with pytest.raises(ValueError, match="bounds"):
        smc.RadianceCache(lower=(0, 0, 0), upper=(0, 1, 1))
    with pytest.raises(ValueError, match="threshold"):
        smc.RadianceCache(threshold=float("nan"))
    with pytest.raises(ValueError):
        smc.RadianceCache(memory_budget_mb=0.0)


def test_records_refine_the_cache_and_leaves_read_as_arrays(tmp_path):
    rng = np.random.default_rng(5)
    c = smc.RadianceCache(threshold=16.0, max_depth=3)
    x, w, L = lobe_records(rng, 60000)
    assert c.record(x, w, L) == len(x)
    s = c.stats()
    assert s["records"] == len(x) and s["splits"] > 0 and s["leaves"] > 1
    # bad records are rejected and counted; the cache stays finite
    bad_L = L[:3].copy()
    bad_L[0, 0] = np.nan
    bad_w = w[:3].copy()
    bad_w[1] = 0.0
    assert c.record(x[:3], bad_w, bad_L) == 1
    assert c.stats()["rejected_records"] == 2
    nodes = c.leaf_at(x[:1000])
    assert nodes.shape == (1000,)
    leaf = c.leaf(int(nodes[0]))
    assert leaf.coefficients().shape[2] == 3 and np.all(np.isfinite(leaf.coefficients()))
    assert int(leaf.counters().sum()) > 0
    with pytest.raises(IndexError):
        c.leaf(10**9)
    # save, load: the same cache, leaf for leaf
    path = str(tmp_path / "cache.smc")
    c.save(path)
    d = smc.RadianceCache.load(path)
    assert d.stats()["leaves"] == s["leaves"] and d.stats()["cells"] == s["cells"]
    for n in np.unique(nodes)[:20]:
        assert np.array_equal(c.leaf(int(n)).coefficients(), d.leaf(int(n)).coefficients())
        assert np.array_equal(c.leaf(int(n)).pdf_coefficients(), d.leaf(int(n)).pdf_coefficients())


def test_a_corrupt_file_raises_value_error_with_the_library_message(tmp_path):
    rng = np.random.default_rng(6)
    c = smc.RadianceCache()
    c.record(*lobe_records(rng, 2000))
    path = tmp_path / "cache.smc"
    c.save(str(path))
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad = tmp_path / "bad.smc"
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="smc::load"):
        smc.RadianceCache.load(str(bad))
    with pytest.raises(ValueError, match="cannot open"):
        smc.RadianceCache.load(str(tmp_path / "missing.smc"))
