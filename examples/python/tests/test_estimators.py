"""The batched estimators, recorders and phase functions from Python: unbiasedness of every
strategy (z-tests with fixed seeds and the thresholds of stats.py), the documented views and
copies, and the errors."""
import math
import threading

import numpy as np
import pytest

import scenario
import smc
from stats import Z, z_of

@pytest.mark.parametrize("strategy", smc.STRATEGIES)
@pytest.mark.parametrize("phase", ["isotropic", "hg"])
def test_every_strategy_is_unbiased_while_it_learns(strategy, phase):
    # E[L(w_i)] under Phi: 1.5 + E[w_i,z] per unit channel, E[w_i] = -g w_o (forward scattering)
    g = 0.5 if phase == "hg" else 0.0
    seed = 11
    _, stages = scenario.run("inscatter", strategy, phase, seed, stages=6, n=50000)
    errors = []
    for s, est in enumerate(stages):
        _, (wo,), _ = scenario.inputs("inscatter", seed, s, 50000)
        exact = (1.5 - g * wo[:, 2].astype(np.float64))[:, None] * np.array([1.0, 2.0, 3.0])
        errors.append(est.astype(np.float64) - exact)
    z = z_of(np.concatenate(errors), 0.0)
    assert np.all(np.abs(z) < Z), z


def test_the_step_estimator_takes_scalar_k():
    cache = smc.RadianceCache()
    est = smc.StepEstimator(cache, "is0_cv0")
    x, (d, _, _), u = scenario.inputs("step", 1, 0, 100)
    b = est.begin(x, d, 0.5, 0.25, smc.Phase.isotropic(), u)
    np.testing.assert_array_equal(b.k_t, np.full(100, 0.5, np.float32))
    np.testing.assert_array_equal(b.k_s, np.full(100, 0.25, np.float32))


@pytest.mark.parametrize("strategy", ["is0_cv0", "is1_cv0", "is1_cv2", "is0_cv2"])
def test_the_step_estimator_is_unbiased(strategy):
    seed = 5
    _, stages = scenario.run("step", strategy, "isotropic", seed, stages=6, n=50000)
    errors = []
    for s, est in enumerate(stages):
        _, (d, k_t, k_s), _ = scenario.inputs("step", seed, s, 50000)
        behind = scenario.field(d).astype(np.float64)
        exact = k_t[:, None] * behind + k_s[:, None] * np.array([1.5, 3.0, 4.5])
        errors.append(est.astype(np.float64) - exact)
    z = z_of(np.concatenate(errors), 0.0)
    assert np.all(np.abs(z) < Z), z


def test_the_learned_cache_reduces_variance():
    # after a few stages, the paper's is1_cv2 against plain MC on the same vertices
    _, mc = scenario.run("inscatter", "is0_cv0", "isotropic", 2, stages=4, n=20000)
    _, smc_ = scenario.run("inscatter", "is1_cv2", "isotropic", 2, stages=4, n=20000)
    assert np.all(smc_[-1].var(axis=0) < 0.25 * mc[-1].var(axis=0))


def test_immediate_learning_is_unbiased_and_refines():
    cache = smc.RadianceCache(threshold=32.0)
    est = smc.InscatterEstimator(cache, "is1_cv2")
    rec = smc.ImmediateRecorder(cache)
    ph = smc.Phase.isotropic()
    out = []
    for s in range(20):
        x, (wo,), u = scenario.inputs("inscatter", 9, s, 2000)
        b = est.begin(x, wo, ph, u)
        out.append(est.finish(b, scenario.field(b.direction), rec))
    assert cache.stats()["splits"] > 0 and cache.stats()["records"] == 40000
    z = z_of(np.concatenate(out).astype(np.float64), np.array([1.5, 3.0, 4.5]))
    assert np.all(np.abs(z) < Z), z


def test_phase_functions_sample_their_density():
    n = 200000
    wo = smc.st_to_direction(smc.uniform((n, 2), 1, 0))
    u = smc.uniform((n, 2), 1, 1)
    for ph, g in [(smc.Phase.isotropic(), 0.0), (smc.Phase.henyey_greenstein(0.7), 0.7),
                  (smc.Phase.double_henyey_greenstein(0.8, -0.3, 0.7), 0.7 * 0.8 - 0.3 * 0.3)]:
        wi, pdf = ph.sample(wo, u)
        assert np.allclose(pdf, ph.eval(wo, wi), rtol=1e-4)  # wi renormalised: rounding at the peak
        # E[1/p] = 4 pi: the draws follow the returned density, which is normalised
        assert abs(z_of((1.0 / pdf.astype(np.float64))[:, None], 4 * math.pi)[0]) < Z
        # the mean cosine with the travel direction -w_o is g
        mu = -np.sum(wo.astype(np.float64) * wi, axis=-1)
        assert abs(z_of(mu[:, None], g)[0]) < Z
    tab = smc.Phase.tabulated([1.0, 2.0, 4.0])
    wi, pdf = tab.sample(wo, u)
    assert abs(z_of((1.0 / pdf.astype(np.float64))[:, None], 4 * math.pi)[0]) < Z
    with pytest.raises(ValueError, match="negative"):
        smc.Phase.tabulated([1.0, -1.0])


def test_batches_are_views_and_results_are_owned():
    cache = smc.RadianceCache()
    est = smc.InscatterEstimator(cache)
    x, (wo,), u = scenario.inputs("inscatter", 1, 0, 1000)
    b = est.begin(x.reshape(10, 100, 3), wo.reshape(10, 100, 3), smc.Phase.isotropic(),
                  u.reshape(10, 100, 3))
    assert len(b) == 1000 and b.shape == (10, 100)
    d = b.direction
    assert d.shape == (10, 100, 3) and d.dtype == np.float32
    # a view of the batch's C++ memory: no copy, read-only, kept alive by its base
    assert not d.flags.owndata and not d.flags.writeable
    assert isinstance(d.base, smc.VertexBatch)
    assert np.shares_memory(d, b.direction)
    for name in ["position", "wo", "pdf", "factor", "G", "g"]:
        v = getattr(b, name)
        assert not v.flags.owndata and not v.flags.writeable and isinstance(v.base, smc.VertexBatch)
    with pytest.raises(ValueError):
        d[0, 0, 0] = 1.0
    np.testing.assert_array_equal(b.position.reshape(-1, 3), x)
    copy = d.copy()
    L = scenario.field(d)
    est_out = est.finish(b, L)
    del b
    np.testing.assert_array_equal(d, copy)  # the view outlives the name
    # results are new arrays, owned by Python, of the batch's shape
    assert est_out.shape == (10, 100, 3) and est_out.flags.owndata and est_out.flags.c_contiguous
    assert np.all(np.isfinite(est_out)) and np.all(np.isfinite(copy))
    # copies are copies: writing one does not change the cache
    node = int(cache.leaf_at(np.zeros(3, np.float32)))
    c = cache.leaf(node).coefficients()
    before = c.copy()
    c[...] = 7.0
    np.testing.assert_array_equal(cache.leaf(node).coefficients(), before)
    # inputs are not written; other dtypes are converted
    x64 = x.astype(np.float64)
    before = x64.copy()
    est.begin(x64, wo, smc.Phase.isotropic(), u)
    np.testing.assert_array_equal(x64, before)


def test_bad_input_raises_or_is_counted():
    cache = smc.RadianceCache()
    other = smc.RadianceCache()
    with pytest.raises(ValueError, match="unknown strategy 'is2_cv0'"):
        smc.InscatterEstimator(cache, "is2_cv0")
    est = smc.InscatterEstimator(cache, "is1_cv2")
    x, (wo,), u = scenario.inputs("inscatter", 1, 0, 100)
    ph = smc.Phase.isotropic()
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        est.begin(x, wo, ph, u + 1.0)
    with pytest.raises(ValueError, match="same leading shape"):
        est.begin(x, wo[:50], ph, u)
    with pytest.raises(ValueError, match="same leading shape"):
        est.begin(x.reshape(10, 10, 3), wo.reshape(10, 10, 3), ph, u)
    b = est.begin(x, wo, ph, u)
    with pytest.raises(ValueError, match="did not begin"):
        smc.InscatterEstimator(cache, "is1_cv2").finish(b, scenario.field(b.direction))
    with pytest.raises(ValueError, match="another cache"):
        est.finish(b, scenario.field(b.direction), smc.StagedRecorder(other))
    with pytest.raises(TypeError):
        est.finish(b, scenario.field(b.direction), "recorder")
    # NaN radiance: the estimate is G, the record is rejected and counted
    L = scenario.field(b.direction)
    L[:10] = np.nan
    rec = smc.StagedRecorder(cache)
    out = est.finish(b, L, rec)
    np.testing.assert_array_equal(out[:10], b.G[:10])
    assert rec.rejected == 10
    summary = smc.merge_stage(cache, [rec])
    assert summary["rejected"] == 10 and summary["records"] == 90
    # a path key begun twice in one stage: merge_stage refuses and applies nothing
    r1, r2 = smc.StagedRecorder(cache), smc.StagedRecorder(cache)
    for r in (r1, r2):
        b = est.begin(x, wo, ph, u)
        est.finish(b, scenario.field(b.direction), r, np.arange(100, dtype=np.uint64))
    records = cache.stats()["records"]
    with pytest.raises(ValueError, match="begun twice"):
        smc.merge_stage(cache, [r1, r2])
    assert cache.stats()["records"] == records and r1.records == 100
    r2.clear()
    assert smc.merge_stage(cache, [r1, r2])["records"] == 100
    with pytest.raises(ValueError, match="2\\*\\*63"):
        est.finish(est.begin(x, wo, ph, u), L, r1, np.full(100, 2**63, dtype=np.uint64))
    with pytest.raises(ValueError, match="integer"):
        est.finish(est.begin(x, wo, ph, u), L, r1, np.arange(100) + 0.5)
    with pytest.raises(ValueError, match=">= 0"):
        est.finish(est.begin(x, wo, ph, u), L, r1, -np.ones(100, dtype=np.int64))
    with pytest.raises(TypeError, match="VertexBatch"):
        est.finish("a batch", L)
    # a batch is recorded once; its estimates may be asked for again
    b2 = est.begin(x, wo, ph, u)
    first = est.finish(b2, L, smc.StagedRecorder(cache))
    with pytest.raises(ValueError, match="recorded already"):
        est.finish(b2, L, smc.StagedRecorder(cache))
    np.testing.assert_array_equal(est.finish(b2, L), first)
    # a NaN point: its query is clamped into a leaf and counted, its record rejected and counted
    xn = x.copy()
    xn[:5, 0] = np.nan
    rn = smc.StagedRecorder(cache)
    outside = cache.stats()["outside_points"]
    out = est.finish(est.begin(xn, wo, ph, u), scenario.field(wo), rn)
    assert np.all(np.isfinite(out)) and rn.rejected == 5 and rn.records == 95
    assert cache.stats()["outside_points"] == outside + 5
    with pytest.raises(ValueError, match="keys name paths"):
        est.finish(b, L, None, np.arange(100, dtype=np.uint64))
    with pytest.raises(ValueError, match="finite"):
        smc.Phase.henyey_greenstein(float("nan"))


def test_threads_share_a_cache_and_learn_what_one_thread_learns(tmp_path):
    """Two Python threads begin and finish into their own recorders at once (the GIL released,
    the cache's lock shared); with keys, the merged cache is the one-thread cache."""
    def learn(threads):
        cache = smc.RadianceCache(threshold=32.0)
        est = smc.InscatterEstimator(cache, "is1_cv2")
        ph = smc.Phase.henyey_greenstein(0.3)
        recs = [smc.StagedRecorder(cache) for _ in range(threads)]
        for s in range(4):
            x, (wo,), u = scenario.inputs("inscatter", 4, s, 40000)
            keys = np.arange(s * 40000, (s + 1) * 40000, dtype=np.uint64)
            parts = np.array_split(np.arange(40000), threads)

            def work(r, idx):
                b = est.begin(x[idx], wo[idx], ph, u[idx])
                est.finish(b, scenario.field(b.direction), r, keys[idx])

            pool = [threading.Thread(target=work, args=(r, idx)) for r, idx in zip(recs, parts)]
            for t in pool:
                t.start()
            for t in pool:
                t.join()
            smc.merge_stage(cache, recs, threads=threads)
        path = str(tmp_path / f"{threads}.smc")
        cache.save(path)
        return open(path, "rb").read()

    assert learn(1) == learn(2)


def test_leaf_views_are_the_inspect_pictures():
    cache, _ = scenario.run("inscatter", "is1_cv2", "isotropic", 3, stages=3)
    node = int(cache.leaf_at(np.array([0.3, -0.2, 0.1], np.float32)))
    leaf = cache.leaf(node)
    g = leaf.radiance_image(64, 32)
    p = leaf.pdf_image(64, 32)
    assert g.shape == (32, 64, 3) and p.shape == (32, 64)
    # pixel (i, j) is the direction at s = (i + 0.5)/64, t = (j + 0.5)/32
    st = np.stack(np.meshgrid((np.arange(64) + 0.5) / 64, (np.arange(32) + 0.5) / 32), -1)
    w = smc.st_to_direction(st.astype(np.float32))
    np.testing.assert_allclose(p, leaf.pdf(w) * 4 * math.pi, rtol=1e-6)
    np.testing.assert_allclose(g, leaf.radiance(w), rtol=1e-5, atol=1e-6)
    # the field grows with w_z: the top rows (t = 0, w_z = 1) are brighter than the bottom
    assert g[0].mean() > g[-1].mean()
    assert set(leaf.policy) == {"use", "beta", "count"}
    cut = cache.slice("z", 0.1, 32)
    assert cut["leaf"].shape == (32, 32) and cut["leaf"].dtype == np.uint32
    assert np.all(cut["depth"] == np.vectorize(cache.depth)(cut["leaf"]))
    with pytest.raises(ValueError, match="axis"):
        cache.slice("w")


def test_one_vertex_and_empty_batches_keep_their_shapes():
    cache = smc.RadianceCache()
    est = smc.InscatterEstimator(cache)
    ph = smc.Phase.isotropic()
    b = est.begin(np.zeros(3), np.array([0.0, 0.0, 1.0]), ph, np.full(3, 0.5))
    assert b.shape == () and b.direction.shape == (3,) and b.pdf.shape == ()
    assert est.finish(b, np.ones(3)).shape == (3,)
    e = est.begin(np.zeros((0, 3)), np.zeros((0, 3)), ph, np.zeros((0, 3)))
    assert len(e) == 0 and e.direction.shape == (0, 3) and e.pdf.shape == (0,)
    assert est.finish(e, np.zeros((0, 3))).shape == (0, 3)
    # keys of another dtype or layout are converted (a strided view included)
    x, (wo,), u = scenario.inputs("inscatter", 1, 0, 10)
    r = smc.StagedRecorder(cache)
    est.finish(est.begin(x, wo, ph, u), np.ones((10, 3)), r, np.arange(20, dtype=np.uint64)[::2])
    est.finish(est.begin(x, wo, ph, u), np.ones((10, 3)), r, np.arange(0, 20, 2))  # int64
    with pytest.raises(ValueError, match="begun twice"):
        smc.merge_stage(cache, [r])  # the second call began 0, 2, 4, ... again
    with pytest.raises(ValueError, match="listed twice"):
        smc.merge_stage(cache, [r, r])


def test_recorders_do_not_change_the_cache(tmp_path):
    """Three recorders with explicit keys learn the cache one recorder with automatic keys
    learns (the same order of keys)."""
    one, _ = scenario.run("inscatter", "is1_cv2", "isotropic", 3, recorders=1)
    three, _ = scenario.run("inscatter", "is1_cv2", "isotropic", 3, recorders=3)
    assert one.stats()["splits"] > 0
    one.save(str(tmp_path / "one.smc"))
    three.save(str(tmp_path / "three.smc"))
    assert (tmp_path / "one.smc").read_bytes() == (tmp_path / "three.smc").read_bytes()
