// The vertex distribution (docs/method.md, "The vertex distribution") in each of its forms,
// and the update side's one record type (cache_record.hpp): records with and without a hint.
#include "smc/estimator.hpp"
#include "smc/random.hpp"
#include "smc/surface_estimator.hpp"

#include "fields.hpp"
#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <type_traits>
#include <vector>

using namespace smc;
using smc_test::field_kind;

namespace {

radiance_cache_config test_config() {
  radiance_cache_config c;
  c.threshold = 32.0;
  c.max_depth = 3;
  c.harmonics = true;        // for the harmonic form (the others do not read them)
  c.policy.enabled = false;  // the distributions themselves
  return c;
}

glm::vec3 next3(pcg32& rng) { return {rng.next_float(), rng.next_float(), rng.next_float()}; }

const glm::dvec3 kChannelWeights(0.2, 0.5, 0.3);

// A cache learned from is1_cv2 in-scatter estimates of the lobe field near x.
struct learned {
  radiance_cache<glm::vec3> cache{test_config()};
  learned(const glm::vec3& x, int n) {
    const inscatter_estimator<is1_cv2> est(cache);
    immediate_recorder<> rec(cache);
    const isotropic_phase iso;
    pcg32 rng(71, 3);
    for (int i = 0; i < n; ++i) {
      const glm::vec3 p = x + (next3(rng) - 0.5f) * 0.1f;
      const auto s = est.begin(p, {0, 0, 1}, iso, next3(rng));
      est.finish(s, smc_test::field(field_kind::lobe, s.direction()) + 0.2f, rec);
    }
  }
};

// Over n draws of d: E[g/p] = G and E[Φ/p] = ∫Φ = 1 (z-tests: the second fails if the
// sampling misses part of Φ's support, e.g. a lost ε floor), and pdf(ω) and control(ω) agree
// with the sample's pdf and g (but for draws the (s, t) → ω → (s, t) round trip moves to a
// neighbouring cell).
template <typename D>
void check_control_and_pdf(const D& d, pcg32& rng, int n) {
  smc_test::batch_stat ratio(n), weight(n);
  std::uint64_t mismatch = 0, control_mismatch = 0, carried_mismatch = 0;
  for (int i = 0; i < n; ++i) {
    const auto s = d.sample(next3(rng));
    mismatch += !(std::abs(d.pdf(s.direction) - s.pdf) <= 1e-4f * s.pdf);
    // the p_cache a sample carries is the one a lookup of its cell gives, bit for bit
    auto looked_up = s;
    looked_up.cache_pdf = -1.0f;
    for (float e : {0.1f, 0.5f, 1.0f})
      carried_mismatch += !(d.pdf_with(s, e) == d.pdf_with(looked_up, e));
    const glm::vec3 g = d.control(s);
    control_mismatch +=
        !(glm::length(d.control(s.direction) - g) <= 1e-4f * (1.0f + glm::length(g)));
    ratio.add(glm::dot(glm::dvec3(g) / double(s.pdf) - glm::dvec3(d.integral()), kChannelWeights));
    weight.add(double(d.factor(s.direction)) / double(s.pdf) - 1.0);
  }
  INFO("E[g/p] - G = " << ratio.mean() << " se " << ratio.standard_error() << "; E[Φ/p] - 1 = "
                       << weight.mean() << " se " << weight.standard_error() << "; pdf mismatches "
                       << mismatch << ", control mismatches " << control_mismatch);
  CHECK(std::abs(ratio.mean()) <= smc_test::batch_stat::z_threshold * ratio.standard_error());
  CHECK(std::abs(weight.mean()) <= smc_test::batch_stat::z_threshold * weight.standard_error());
  CHECK(double(mismatch) <= 1e-4 * n);
  CHECK(double(control_mismatch) <= 1e-4 * n);
  CHECK(carried_mismatch == 0);
}

// The same tree, and per leaf the same record count, and coefficients, PDF weights (which g̃
// moves) and residual moment equal up to rounding: a hint-less record evaluates g̃ at the
// (s, t) of its direction, the hinted one at the (s, t) it was drawn at, one (s, t) → ω → (s, t)
// round trip apart, which on rare draws lands in the neighbouring cell (at most 2 cells of a
// leaf may differ).
bool close_caches(const radiance_cache<glm::vec3>& a, const radiance_cache<glm::vec3>& b) {
  if (a.stats().nodes != b.stats().nodes || a.stats().records != b.stats().records) return false;
  bool eq = true;
  a.tree().for_each_leaf([&](std::uint32_t n, const directional_cache<glm::vec3>& leaf) {
    const auto& o = b.leaf(n);
    if (!(o.shape() == leaf.shape()) || o.counter_sum() != leaf.counter_sum()) {
      eq = false;
      return;
    }
    std::uint32_t differ = 0;
    for (std::uint32_t k = 0; k < leaf.cells(); ++k) {
      const glm::vec3 d = o.coefficient(k) - leaf.coefficient(k);
      const float q = leaf.pdf_coefficient(k), dq = o.pdf_coefficient(k) - q;
      differ += !(o.counter(k) == leaf.counter(k) &&
                  glm::length(d) <= 1e-5f * (1.0f + glm::length(leaf.coefficient(k))) &&
                  std::abs(dq) <= 1e-4f * (1e-6f + std::abs(q)));
    }
    eq &= differ <= 2;
    eq &= std::abs(o.residual_second_moment() - leaf.residual_second_moment()) <=
          1e-3f * (1.0f + leaf.residual_second_moment());
  });
  return eq;
}

}  // namespace

TEST_CASE("each form's control variate integrates to its G, and pdf matches sample",
          "[distribution]") {
  const glm::vec3 x(0.3f, -0.4f, 0.2f), wo = glm::normalize(glm::vec3(0.3f, 0.2f, -0.9f));
  const learned l(x, 60000);
  const leaf_view<glm::vec3> leaf = l.cache.view(x);
  REQUIRE_FALSE(leaf.uniform());
  REQUIRE(leaf.shape().cells() <= lobe_table::capacity);
  const henyey_greenstein hg(0.6f);
  const surface_lobe lobe{glm::normalize(glm::vec3(0.2f, 0.1f, 1.0f))};
  const cell_centre_table centres(lobe_table::capacity);
  pcg32 rng(5, 9);
  using D = vertex_distribution<is1_cv2, glm::vec3, henyey_greenstein>;
  using S = vertex_distribution<is1_cv2, glm::vec3, surface_lobe>;

  SECTION("cache: the paper's g = g̃/4π, G = the leaf's mean") {
    const D d(leaf, hg, wo, 0.2f);
    REQUIRE(d.form() == vertex_form::cache);
    CHECK(d.integral() == leaf.mean());
    check_control_and_pdf(d, rng, 400000);
  }
  SECTION("product of a phase function: G = (4π/N)·Σ c_k·Φ_k") {
    lobe_table t;
    t.fill(centres, leaf.shape(), hg, wo);
    const D d(leaf, hg, wo, 0.2f, &t);
    REQUIRE(d.form() == vertex_form::product);
    REQUIRE(d.product());
    glm::dvec3 brute(0.0);
    const glm::vec3* c = centres.find(leaf.shape());
    for (std::uint32_t k = 0; k < leaf.shape().cells(); ++k)
      brute += glm::dvec3(leaf.coefficient(k)) * double(hg.eval(wo, c[k]));
    brute *= 4.0 * 3.14159265358979323846 / double(leaf.shape().cells());
    CHECK(glm::length(glm::dvec3(d.integral()) - brute) <= 1e-5 * glm::length(brute));
    check_control_and_pdf(d, rng, 400000);
  }
  SECTION("product of a surface lobe, and a table of another shape") {
    lobe_table t;
    t.fill(centres, leaf.shape(), lobe, wo);
    const S d(leaf, lobe, wo, 0.3f, &t);
    REQUIRE(d.form() == vertex_form::product);
    check_control_and_pdf(d, rng, 400000);
    // ε = 0 asked: raised to the floor, so the lobe still covers the horizon's slivers
    const S floor(leaf, lobe, wo, 0.0f, &t);
    CHECK(floor.defensive() == min_product_defensive);
    check_control_and_pdf(floor, rng, 400000);
    // an explicit product form without a fitting table falls back to the cache form
    CHECK(S(leaf, lobe, wo, 0.3f, vertex_form::product, nullptr).form() == vertex_form::cache);
    lobe_table other;
    other.fill(centres, grid_shape{2, 1}, lobe, wo);
    CHECK(S(leaf, lobe, wo, 0.3f, &other).form() == vertex_form::cache);
  }
  SECTION("harmonic: G by Funk-Hecke, for HG, a double HG and a tabulated phase") {
    REQUIRE(leaf.harmonics() != nullptr);
    const henyey_greenstein hg9(0.9f), back(-0.3f);
    const double_henyey_greenstein dhg(0.85f, -0.3f, 0.8f);
    std::vector<float> v(33);
    for (int i = 0; i <= 32; ++i) v[std::size_t(i)] = 0.2f + std::pow(float(i) / 32.0f, 6.0f);
    const tabulated_phase tab(v);
    auto run = [&](const auto& ph, const char* name) {
      INFO(name);
      using P = std::decay_t<decltype(ph)>;
      const vertex_distribution<is1_cv2, glm::vec3, P> d(leaf, ph, wo, 0.1f, vertex_form::harmonic,
                                                         nullptr);
      REQUIRE(d.form() == vertex_form::harmonic);
      CHECK(d.defensive() == harmonic_defensive(0.1f, ph.moments(wo)));
      check_control_and_pdf(d, rng, 400000);
      // ∫ g against G by quadrature (midpoints of a 1024 × 2048 (s, t) grid: equal-area)
      glm::dvec3 sum(0.0);
      const int ns = 1024, nt = 2048;
      for (int b = 0; b < nt; ++b)
        for (int a = 0; a < ns; ++a)
          sum += glm::dvec3(d.control(
              st_to_direction({(float(a) + 0.5f) / float(ns), (float(b) + 0.5f) / float(nt)})));
      sum *= 4.0 * 3.14159265358979323846 / (double(ns) * double(nt));
      INFO("quadrature " << sum.x << " " << sum.y << " " << sum.z << ", G " << d.integral().x << " "
                         << d.integral().y << " " << d.integral().z);
      CHECK(glm::length(sum - glm::dvec3(d.integral())) <=
            2e-3 * glm::length(glm::dvec3(d.integral())));
      const vertex_distribution<is0_cv1, glm::vec3, P> is0(leaf, ph, wo, 0.1f,
                                                           vertex_form::harmonic, nullptr);
      CHECK(is0.defensive() == 1.0f);
      check_control_and_pdf(is0, rng, 200000);
      const vertex_distribution<is1_cv0, glm::vec3, P> cv0(leaf, ph, wo, 0.1f,
                                                           vertex_form::harmonic, nullptr);
      CHECK(cv0.integral() == glm::vec3(0.0f));
      check_control_and_pdf(cv0, rng, 200000);
    };
    run(hg, "HG 0.6");
    run(henyey_greenstein(0.05f), "HG 0.05 (a mixture: ε = 0.5)");
    run(hg9, "HG 0.9");
    run(back, "HG -0.3");
    run(dhg, "double HG");
    run(tab, "tabulated");
    // a lobe without moments, or a leaf without harmonics: the cache form
    struct plain_lobe {
      float eval(const glm::vec3&, const glm::vec3&) const { return inv_four_pi; }
      float pdf(const glm::vec3&, const glm::vec3&) const { return inv_four_pi; }
      phase_sample sample(const glm::vec3&, const glm::vec2& u) const {
        return {sample_uniform_sphere(u), inv_four_pi};
      }
    } const pl;
    CHECK(vertex_distribution<is1_cv2, glm::vec3, plain_lobe>(leaf, pl, wo, 0.1f,
                                                              vertex_form::harmonic, nullptr)
              .form() == vertex_form::cache);
    radiance_cache_config off = test_config();
    off.harmonics = false;
    radiance_cache<glm::vec3> bare(off);
    CHECK(D(bare.view(x), hg, wo, 0.1f, vertex_form::harmonic, nullptr).form() ==
          vertex_form::cache);
  }
  SECTION("lobe: no control variate, the lobe's density") {
    const S d(leaf, lobe, wo, 0.3f, vertex_form::lobe, nullptr);
    CHECK(d.defensive() == 1.0f);
    CHECK(d.integral() == glm::vec3(0.0f));
    for (int i = 0; i < 1000; ++i) {
      const auto s = d.sample(next3(rng));
      CHECK(d.control(s) == glm::vec3(0.0f));
      CHECK(s.pdf == Approx(lobe.pdf(wo, s.direction)).epsilon(1e-5));
    }
  }
  SECTION("cv0 and is0") {
    lobe_table t;
    t.fill(centres, leaf.shape(), hg, wo);
    const vertex_distribution<is1_cv0, glm::vec3, henyey_greenstein> cv0(leaf, hg, wo, 0.2f, &t);
    CHECK(cv0.integral() == glm::vec3(0.0f));
    CHECK(cv0.product());
    const vertex_distribution<is0_cv2, glm::vec3, henyey_greenstein> is0(leaf, hg, wo, 0.2f, &t);
    CHECK(is0.defensive() == 1.0f);
    CHECK_FALSE(is0.product());
    CHECK(is0.integral() == D(leaf, hg, wo, 0.2f, &t).integral());
    check_control_and_pdf(is0, rng, 200000);
  }
}

TEST_CASE("a distribution is current until its table is refilled", "[distribution]") {
  const learned l(glm::vec3(0.0f), 2000);
  const leaf_view<glm::vec3> leaf = l.cache.view(glm::vec3(0.0f));
  const henyey_greenstein hg(0.5f), other(-0.5f);
  const cell_centre_table centres(lobe_table::capacity);
  const glm::vec3 wo(0.0f, 0.0f, 1.0f);
  lobe_table t;
  t.fill(centres, leaf.shape(), hg, wo);
  const vertex_distribution<is1_cv2, glm::vec3, henyey_greenstein> d(leaf, hg, wo, 0.1f, &t);
  REQUIRE(d.form() == vertex_form::product);
  CHECK(d.current());
  t.fill(centres, leaf.shape(), other, wo);  // another lobe: d's G and sum no longer match
  CHECK_FALSE(d.current());
}

TEST_CASE("a leaf view is current until the cache changes", "[distribution]") {
  radiance_cache<glm::vec3> cache(test_config());
  const glm::vec3 x(0.1f, 0.2f, 0.3f);
  const auto before = cache.snapshot().epoch();
  const leaf_view<glm::vec3> v = cache.view(x);
  CHECK(v.current());
  CHECK(cache.record<cv_order::linear>(x, {0, 0, 1}, glm::vec3(1.0f)));  // immediate: a change
  CHECK_FALSE(v.current());
  CHECK(cache.snapshot().epoch() > before);
  CHECK(cache.view(x).current());
  // a stage boundary changes it too; a rejected record does not
  const leaf_view<glm::vec3> w = cache.view(x);
  CHECK_FALSE(cache.record<cv_order::linear>(x, {0, 0, 0}, glm::vec3(1.0f)));
  CHECK(w.current());
  std::vector<staged_recorder<glm::vec3>> buffers(1);
  merge_stage(cache, buffers);
  CHECK_FALSE(w.current());
  // assigning to the cache, or moving from it, changes it too
  const leaf_view<glm::vec3> before_copy = cache.view(x);
  radiance_cache<glm::vec3> other(test_config());
  cache = other;
  CHECK_FALSE(before_copy.current());
  const leaf_view<glm::vec3> before_move = cache.view(x);
  radiance_cache<glm::vec3> moved(std::move(cache));
  CHECK_FALSE(before_move.current());
  CHECK(moved.view(x).current());
}

TEST_CASE("a record without a hint learns what the hinted record of the same direction does",
          "[distribution][recorder]") {
  // two caches fed the same (x, ω, L, residual): one with the estimator's hints, one without
  radiance_cache<glm::vec3> a(test_config()), b(test_config());
  const inscatter_estimator<is1_cv2> ea(a);
  const isotropic_phase iso;
  pcg32 rng(12, 4);
  SECTION("immediate") {
    immediate_recorder<> ra(a), rb(b);
    for (int i = 0; i < 20000; ++i) {
      const glm::vec3 x = next3(rng) * 2.0f - 1.0f;
      const auto s = ea.begin(x, {0, 0, 1}, iso, next3(rng));
      const glm::vec3 L = smc_test::field(field_kind::lobe, s.direction());
      ea.finish(s, L, ra);
      const float r2 = detail::mean_square(glm::vec3(s.value(L) - s.G));
      rb.record<cv_order::linear>(cache_record<glm::vec3>{x, s.direction(), L, std::nullopt, r2});
    }
    CHECK(a.stats().splits > 0);
    CHECK(close_caches(a, b));
  }
  SECTION("staged: the hint from the recorder's cache; without one, rejected and counted") {
    std::vector<staged_recorder<glm::vec3>> ba(1), bb{staged_recorder<glm::vec3>(b)}, none(1);
    for (int stage = 0; stage < 8; ++stage) {
      ba[0].begin_path(std::uint64_t(stage));
      bb[0].begin_path(std::uint64_t(stage));
      none[0].begin_path(std::uint64_t(stage));
      for (int i = 0; i < 4000; ++i) {
        const glm::vec3 x = next3(rng) * 2.0f - 1.0f;
        const auto s = ea.begin(x, {0, 0, 1}, iso, next3(rng));
        const glm::vec3 L = smc_test::field(field_kind::lobe, s.direction());
        ea.finish(s, L, ba[0]);
        const float r2 = detail::mean_square(glm::vec3(s.value(L) - s.G));
        const cache_record<glm::vec3> r{x, s.direction(), L, std::nullopt, r2};
        bb[0].record<cv_order::linear>(r);
        none[0].record<cv_order::linear>(r);
      }
      CHECK(none[0].unhinted() == 4000);
      CHECK(none[0].rejected() == 4000);
      CHECK(none[0].records().empty());
      none[0].clear();
      merge_stage(a, ba);
      merge_stage(b, bb);
    }
    CHECK(a.stats().splits > 0);
    CHECK(close_caches(a, b));
    // a hint-less record the cache would reject is rejected by the recorder
    bb[0].begin_path(99);
    bb[0].record<cv_order::linear>(
        cache_record<glm::vec3>{glm::vec3(0.0f), glm::vec3(0.0f), glm::vec3(1.0f)});
    CHECK(bb[0].rejected() == 1);
    CHECK(bb[0].records().empty());
  }
}
