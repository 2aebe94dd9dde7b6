// The SMC estimators: unbiased for every strategy and phase function while the cache learns,
// variance reduction, negative deeper estimates, bad input, and no allocation in begin().
#include "smc/estimator.hpp"
#include "smc/random.hpp"
#include "smc/ray_estimator.hpp"

#include "allocation_counter.hpp"
#include "fields.hpp"
#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

using namespace smc;
using smc_test::field_kind;

namespace {

constexpr double kBatchZ = smc_test::batch_stat::z_threshold;

// The strategies themselves: the vertex policy off (tests/test_vertex_policy.cpp tests it).
radiance_cache_config test_config(double threshold = 32.0) {
  radiance_cache_config c;
  c.threshold = threshold;
  c.max_depth = 4;
  c.policy.enabled = false;
  return c;
}

glm::vec3 random_point(pcg32& rng) {
  return glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
}

using batch_stat = smc_test::batch_stat;

const glm::dvec3 kChannelWeights(1.0, 2.0, 3.0);  // a weighted sum also catches swapped channels

// n successive in-scatter estimates at random points, the cache learning along the way.
// noise: L is multiplied by 1 + noise·(2U - 1) (unit mean); fixed_point: all estimates at
// one point (one leaf) instead of uniform points in the box.
template <typename Strategy, typename Phase>
batch_stat run_inscatter(field_kind f, const Phase& phase, const glm::vec3& wo, int n,
                         std::uint64_t seed, float defensive, const glm::dvec3& exact,
                         float noise = 1.0f, bool fixed_point = false, int stage = 0,
                         bool phase_aware = false, phase_method method = phase_method::product) {
  radiance_cache_config cfg = test_config();
  cfg.harmonics = phase_aware && method == phase_method::harmonic;
  radiance_cache<glm::vec3> cache(cfg);
  const inscatter_estimator<Strategy> est(cache, defensive, phase_aware, method);
  immediate_recorder<> rec(cache);
  std::vector<staged_recorder<glm::vec3>> staged(1);  // stage > 0: merge every `stage` estimates
  pcg32 rng(seed, 11);
  batch_stat stat(n);
  for (int i = 0; i < n; ++i) {
    if (stage > 0) staged[0].begin_path(std::uint64_t(i));
    const glm::vec3 x = fixed_point ? glm::vec3(0.1f, 0.2f, 0.3f) : random_point(rng);
    const auto s = est.begin(x, wo, phase, {rng.next_float(), rng.next_float(), rng.next_float()});
    const glm::vec3 L =
        smc_test::field(f, s.direction()) * (1.0f + noise * (2.0f * rng.next_float() - 1.0f));
    const glm::vec3 v = stage > 0 ? est.finish(s, L, staged[0]) : est.finish(s, L, rec);
    if (stage > 0 && (i + 1) % stage == 0) merge_stage(cache, staged);
    stat.add(glm::dot(glm::dvec3(v) - exact, kChannelWeights));
  }
  return stat;
}

// An estimator over a cache that learned the lobe field (20 000 estimates at random points,
// ω_o = +z, with `phase`): a learned, non-uniform cache.
template <typename Strategy = is1_cv2>
struct learned_lobe {
  radiance_cache<glm::vec3> cache{test_config()};
  const inscatter_estimator<Strategy> est{cache};
  immediate_recorder<> rec{cache};
  pcg32 rng;
  template <typename Phase>
  learned_lobe(std::uint64_t seed, std::uint64_t stream, const Phase& phase) : rng(seed, stream) {
    for (int i = 0; i < 20000; ++i) {
      const auto s = est.begin(random_point(rng), {0, 0, 1}, phase,
                               {rng.next_float(), rng.next_float(), rng.next_float()});
      est.finish(s, smc_test::field(field_kind::lobe, s.direction()), rec);
    }
  }
};

template <typename Strategy>
void check_inscatter_unbiased(std::uint64_t seed) {
  const glm::vec3 wo = glm::normalize(glm::vec3(0.2f, -0.6f, 0.5f));
  const isotropic_phase iso;
  const henyey_greenstein fwd(0.3f), back(-0.3f), strong(0.6f), sharp(0.9f);
  const double_henyey_greenstein dhg(0.85f, -0.4f, 0.8f);
  std::vector<float> table(33);
  for (int i = 0; i <= 32; ++i) table[std::size_t(i)] = 0.1f + std::pow(float(i) / 32.0f, 8.0f);
  const tabulated_phase tab(table);
  for (field_kind f : {field_kind::smooth, field_kind::lobe, field_kind::hemisphere}) {
    auto check = [&](const auto& phase, const char* phase_name, float defensive, int stage = 0,
                     bool phase_aware = false, phase_method method = phase_method::product) {
      const glm::dvec3 exact = smc_test::exact_integral(f, phase, wo);
      const auto stat = run_inscatter<Strategy>(f, phase, wo, 100000, seed++, defensive, exact,
                                                1.0f, false, stage, phase_aware, method);
      INFO(Strategy::name() << " " << smc_test::field_name(f) << " " << phase_name << " eps "
                            << defensive << (phase_aware ? " phase-aware" : "")
                            << (method == phase_method::harmonic ? " harmonic" : "") << ": bias "
                            << stat.mean() << " se " << stat.standard_error());
      CHECK(std::abs(stat.mean()) <= kBatchZ * stat.standard_error());
    };
    check(iso, "isotropic", 0.0f);
    check(fwd, "HG +0.3", 0.0f);
    check(back, "HG -0.3", 0.0f);
    if (Strategy::importance_sampling) check(fwd, "HG +0.3", 0.1f);
    check(fwd, "HG +0.3 staged (stages of 1000)", 0.0f, 1000);
    check(strong, "HG +0.6", 0.1f, 0, true);
    check(back, "HG -0.3", 0.0f, 1000, true);
    const auto H = phase_method::harmonic;
    check(sharp, "HG +0.9", 0.1f, 0, true, H);
    check(back, "HG -0.3", 0.0f, 1000, true, H);
    check(dhg, "double HG", 0.1f, 0, true, H);
    check(tab, "tabulated", 0.1f, 1000, true, H);
  }
}

}  // namespace

TEMPLATE_TEST_CASE("in-scatter estimates are unbiased while the cache learns", "[estimator]",
                   is0_cv0, is0_cv1, is0_cv2, is1_cv0, is1_cv1, is1_cv2) {
  check_inscatter_unbiased<TestType>(1000);
}

TEMPLATE_TEST_CASE("ray-marching step estimates are unbiased for the discretised step",
                   "[estimator]", is0_cv0, is0_cv1, is0_cv2, is1_cv0, is1_cv1, is1_cv2) {
  const glm::vec3 dir = glm::normalize(glm::vec3(0.2f, 0.9f, -0.4f));
  const float k_t = 0.55f, k_s = 0.35f;  // e^{-σΔ} and (1 - e^{-σΔ})·α
  std::uint64_t seed = 2000;
  for (field_kind f : {field_kind::smooth, field_kind::lobe, field_kind::hemisphere}) {
    for (float g : {0.0f, 0.3f}) {
      for (float defensive : {0.0f, 0.1f}) {
        if (defensive > 0.0f && !TestType::importance_sampling) continue;
        const henyey_greenstein phase(g);
        // exact value of the step: k_t·L(ω_ray) + k_s·∫ L Φ(-ω_ray, ·)
        const glm::dvec3 exact = double(k_t) * glm::dvec3(smc_test::field(f, dir)) +
                                 double(k_s) * smc_test::exact_integral(f, phase, -dir);
        radiance_cache<glm::vec3> cache(test_config());
        const step_estimator<TestType> est(cache, defensive);
        immediate_recorder<> rec(cache);
        pcg32 rng(seed++, 12);
        const int n = 100000;
        batch_stat stat(n);
        std::uint64_t transmitted = 0;
        for (int i = 0; i < n; ++i) {
          const auto s =
              est.begin(random_point(rng), dir, k_t, k_s, phase,
                        {rng.next_float(), rng.next_float(), rng.next_float(), rng.next_float()});
          transmitted += !s.scattered;
          const glm::vec3 L = smc_test::field(f, s.direction()) * (2.0f * rng.next_float());
          stat.add(glm::dot(glm::dvec3(est.finish(s, L, rec)) - exact, kChannelWeights));
        }
        INFO(TestType::name() << " " << smc_test::field_name(f) << " g " << g << " eps "
                              << defensive << ": bias " << stat.mean() << " se "
                              << stat.standard_error() << " transmitted " << transmitted);
        CHECK(std::abs(stat.mean()) <= kBatchZ * stat.standard_error());
        CHECK(transmitted > 0);
        CHECK(transmitted < std::uint64_t(n));
      }
    }
  }
}

// The phase-aware control variates (product: g = c_k·Φ(ω_o, ω_k); harmonic) have integral G:
// E[g/p] = G under the view's own sampling (z), and they lower the variance where g̃/4π ignores
// a strong phase (the smooth field, learned at one point, estimated there without recording).
TEST_CASE("the phase-aware control variates are exact and help at g = 0.6 and 0.9", "[estimator]") {
  const glm::vec3 wo = glm::normalize(glm::vec3(0.2f, -0.6f, 0.5f));
  radiance_cache_config cfg = test_config();
  cfg.harmonics = true;
  radiance_cache<glm::vec3> cache(cfg);
  const inscatter_estimator<is1_cv2> plain(cache, 0.1f);
  REQUIRE_FALSE(plain.phase_aware());
  immediate_recorder<> rec(cache);
  pcg32 rng(77, 5);
  const glm::vec3 x(0.1f, 0.2f, 0.3f);
  const henyey_greenstein learn(0.6f);
  for (int i = 0; i < 20000; ++i) {
    const auto s =
        plain.begin(x, wo, learn, {rng.next_float(), rng.next_float(), rng.next_float()});
    plain.finish(s, smc_test::field(field_kind::smooth, s.direction()), rec);
  }
  for (const phase_method method : {phase_method::product, phase_method::harmonic})
    for (const float g : {0.6f, 0.9f}) {
      const henyey_greenstein hg(g);
      const glm::dvec3 exact = smc_test::exact_integral(field_kind::smooth, hg, wo);
      const inscatter_estimator<is1_cv2> aware(cache, 0.1f, true, method);
      REQUIRE(aware.phase_aware());
      double sum = 0.0, sum2 = 0.0, G = 0.0;
      double var_aware = 0.0, var_plain = 0.0, m_aware = 0.0;
      const int n = 200000;
      for (int i = 0; i < n; ++i) {
        const glm::vec3 u{rng.next_float(), rng.next_float(), rng.next_float()};
        const auto a = aware.begin(x, wo, hg, u), b = plain.begin(x, wo, hg, u);
        const double w = double(a.g.y) / double(a.pdf);
        sum += w;
        sum2 += w * w;
        G = double(a.G.y);
        const glm::vec3 L = smc_test::field(field_kind::smooth, a.direction());
        const double ea = double(aware.value(a, L).y) - exact.y,
                     eb = double(plain.value(b, L).y) - exact.y;
        m_aware += ea / n;
        var_aware += ea * ea / n;
        var_plain += eb * eb / n;
      }
      const double mean = sum / n, se = std::sqrt(std::max(sum2 / n - mean * mean, 1e-30) / n);
      INFO((method == phase_method::harmonic ? "harmonic" : "product") << " g " << g);
      INFO("E[g/p] " << mean << " +- " << se << " G " << G);
      CHECK(std::abs(mean - G) <= smc_test::z_threshold * se);
      INFO("mse phase-aware " << var_aware << " plain " << var_plain);
      CHECK(std::abs(m_aware) <= smc_test::z_threshold * std::sqrt(var_aware / n));
      CHECK(var_aware < 0.2 * var_plain);
      WARN("ratio " << var_plain / var_aware);
    }
}

TEST_CASE("negative deeper estimates are used as they are, and stay unbiased", "[estimator]") {
  // Two vertices: the outer one's L is the inner vertex's SMC estimate, which with signed
  // unit-mean noise is often negative. For the isotropic phase the inner value is the constant
  // I = ∫ L/4π, so the outer expectation is I too. Clamping the inner estimate at 0 biases it.
  const isotropic_phase iso;
  const field_kind f = field_kind::smooth;
  const glm::dvec3 exact = smc_test::exact_integral(f, iso, {0, 0, 1});
  radiance_cache<glm::vec3> cache(test_config());
  const inscatter_estimator<is1_cv2> est(cache);
  immediate_recorder<> rec(cache);
  pcg32 rng(3000, 13);
  const int n = 100000;
  batch_stat stat(n);
  std::uint64_t negative = 0;
  for (int i = 0; i < n; ++i) {
    const auto outer = est.begin(random_point(rng), {0, 0, 1}, iso,
                                 {rng.next_float(), rng.next_float(), rng.next_float()});
    const auto inner = est.begin(random_point(rng), -outer.direction(), iso,
                                 {rng.next_float(), rng.next_float(), rng.next_float()});
    const float noise = 1.0f + 4.0f * (rng.next_float() - 0.5f);  // in [-1, 3), mean 1
    const glm::vec3 deeper = est.finish(inner, smc_test::field(f, inner.direction()) * noise, rec);
    negative += deeper.x < 0.0f;
    stat.add(glm::dot(glm::dvec3(est.finish(outer, deeper, rec)) - exact, kChannelWeights));
  }
  INFO("bias " << stat.mean() << " se " << stat.standard_error() << " negative " << negative);
  CHECK(negative > std::uint64_t(n / 20));
  CHECK(std::abs(stat.mean()) <= kBatchZ * stat.standard_error());
  // the cache kept negative coefficients where they arose? At least its records were accepted.
  CHECK(cache.stats().rejected_records == 0);
  CHECK(cache.stats().records == std::uint64_t(2 * n));
}

TEST_CASE("is1_cv2 reduces the error of plain MC on the smooth field", "[estimator]") {
  // RMSE over 16 independent runs of N = 2^15 noise-free estimates in one leaf (T = 32).
  // Measured: is0_cv0's RMSE is about 11 times is1_cv2's; the test asks for 4 (the ratio's
  // own uncertainty from 16 runs is about 25 %).
  const isotropic_phase iso;
  const field_kind f = field_kind::smooth;
  const glm::vec3 wo(0, 0, 1);
  const glm::dvec3 exact = smc_test::exact_integral(f, iso, wo);
  const int runs = 16, n = 1 << 15;
  double mse_mc = 0.0, mse_smc = 0.0;
  for (int r = 0; r < runs; ++r) {
    const auto mc =
        run_inscatter<is0_cv0>(f, iso, wo, n, 4000 + std::uint64_t(r), 0.0f, exact, 0.0f, true);
    const auto smc_run =
        run_inscatter<is1_cv2>(f, iso, wo, n, 5000 + std::uint64_t(r), 0.0f, exact, 0.0f, true);
    mse_mc += mc.mean() * mc.mean() / runs;
    mse_smc += smc_run.mean() * smc_run.mean() / runs;
  }
  const double ratio = std::sqrt(mse_mc / mse_smc);
  INFO("RMSE is0_cv0 " << std::sqrt(mse_mc) << " is1_cv2 " << std::sqrt(mse_smc) << " ratio "
                       << ratio);
  CHECK(ratio >= 4.0);
}

TEST_CASE("non-finite L is not recorded, is counted, and finish() stays finite", "[estimator]") {
  const isotropic_phase iso;
  learned_lobe<> l(6000, 14, iso);  // learn something first
  auto& cache = l.cache;
  const auto& est = l.est;
  auto& rec = l.rec;
  const step_estimator<is1_cv2> step(cache);
  const auto before = cache.stats();
  const auto leaf_before = cache.leaf(cache.leaf_at({0.1f, 0.2f, 0.3f}));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  for (const glm::vec3 bad : {glm::vec3(nan, 0, 0), glm::vec3(0, inf, 0), glm::vec3(0, 0, -inf)}) {
    const auto s = est.begin({0.1f, 0.2f, 0.3f}, {0, 0, 1}, iso, {0.3f, 0.7f, 0.5f});
    const glm::vec3 v = est.finish(s, bad, rec);
    CHECK((std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z)));
    CHECK(v == s.G);  // documented: the snapshot's G
    const auto t =
        step.begin({0.1f, 0.2f, 0.3f}, {0, 1, 0}, 0.5f, 0.4f, iso, {0.2f, 0.5f, 0.5f, 0.5f});
    const glm::vec3 w = step.finish(t, bad, rec);
    CHECK(w == t.G);
  }
  const auto after = cache.stats();
  CHECK(after.rejected_records == before.rejected_records + 6);
  CHECK(after.records == before.records);
  CHECK(after.splits == before.splits);
  const auto& leaf_after = cache.leaf(cache.leaf_at({0.1f, 0.2f, 0.3f}));
  for (std::uint32_t k = 0; k < leaf_after.cells(); ++k) {
    CHECK(leaf_after.coefficient(k) == leaf_before.coefficient(k));
    CHECK(leaf_after.pdf_coefficient(k) == leaf_before.pdf_coefficient(k));
    CHECK(leaf_after.counter(k) == leaf_before.counter(k));
  }
}

TEMPLATE_TEST_CASE("begin_phase is plain MC under any strategy and is not recorded", "[estimator]",
                   is0_cv2, is1_cv0, is1_cv2) {
  const henyey_greenstein hg(0.3f);
  learned_lobe<TestType> l(6100, 15, hg);
  auto& cache = l.cache;
  const auto& est = l.est;
  auto& rec = l.rec;
  auto& rng = l.rng;
  const auto before = cache.stats();
  const glm::vec3 wo = glm::normalize(glm::vec3(0.3f, -0.2f, 0.9f));
  for (int i = 0; i < 100; ++i) {
    const glm::vec3 x = random_point(rng), u{rng.next_float(), rng.next_float(), rng.next_float()};
    const auto s = est.begin_phase(x, wo, hg, u);
    CHECK(!s.reads_cache());
    // the phase function's own draw
    CHECK(glm::length(s.wi - hg.sample(wo, {u.y, u.z}).direction) <= 1e-5f);
    CHECK(s.pdf == Approx(hg.pdf(wo, s.wi)).epsilon(1e-5));
    CHECK(est.begin(x, wo, hg, u).reads_cache());
    const glm::vec3 L = smc_test::field(field_kind::lobe, s.direction());
    CHECK(est.finish(s, L, rec) == L * (s.factor / s.pdf));
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const auto s = est.begin_phase({0.1f, 0.2f, 0.3f}, wo, hg, {0.5f, 0.5f, 0.5f});
  CHECK(est.finish(s, glm::vec3(nan), rec) == glm::vec3(0.0f));
  const auto after = cache.stats();
  CHECK(after.records == before.records);
  CHECK(after.rejected_records == before.rejected_records + 1);  // a NaN is still counted
}

TEST_CASE("begin() allocates nothing", "[estimator]") {
  if (!SMC_TEST_COUNTS_ALLOCATIONS) {
    WARN("allocation counting is off in sanitizer builds");
    return;
  }
  radiance_cache<glm::vec3> cache(test_config());
  const inscatter_estimator<is1_cv2> est(cache, 0.1f);
  const step_estimator<is1_cv2> step(cache, 0.1f);
  immediate_recorder<> rec(cache);
  pcg32 rng(7000, 15);
  const henyey_greenstein hg(0.3f);
  for (int i = 0; i < 50000; ++i) {
    const auto s = est.begin(random_point(rng), {0, 0, 1}, hg,
                             {rng.next_float(), rng.next_float(), rng.next_float()});
    est.finish(s, smc_test::field(field_kind::smooth, s.direction()), rec);
  }
  REQUIRE(cache.stats().splits > 0);
  const std::uint64_t before = g_allocations.load();
  float sink = 0.0f;
  for (int i = 0; i < 10000; ++i) {
    const auto s = est.begin(random_point(rng), {0, 0, 1}, hg,
                             {rng.next_float(), rng.next_float(), rng.next_float()});
    const auto t =
        step.begin(random_point(rng), {0, 1, 0}, 0.5f, 0.4f, hg,
                   {rng.next_float(), rng.next_float(), rng.next_float(), rng.next_float()});
    sink += s.pdf + t.pdf;
  }
  CHECK(g_allocations.load() == before);
  CHECK(sink > 0.0f);
}

TEST_CASE("the callback wrapper equals begin + trace + finish", "[estimator]") {
  radiance_cache<glm::vec3> a(test_config()), b(test_config());
  const inscatter_estimator<is1_cv2> ea(a), eb(b);
  immediate_recorder<> ra(a), rb(b);
  const isotropic_phase iso;
  pcg32 rng(8000, 16);
  for (int i = 0; i < 5000; ++i) {
    const glm::vec3 x = random_point(rng);
    const glm::vec3 u{rng.next_float(), rng.next_float(), rng.next_float()};
    auto trace = [](const glm::vec3&, const glm::vec3& w) {
      return smc_test::field(field_kind::lobe, w);
    };
    const glm::vec3 v1 = ea.estimate(x, {0, 0, 1}, iso, u, trace, ra);
    const auto s = eb.begin(x, {0, 0, 1}, iso, u);
    const glm::vec3 L = trace(x, s.direction());
    const glm::vec3 v2 = eb.finish(s, L, rb);
    REQUIRE(v1 == v2);
    // the affine form a wavefront renderer accumulates forward
    const glm::vec3 affine = s.offset() + s.weight() * L;
    REQUIRE(glm::length(affine - v2) <= 1e-4f * (1.0f + glm::length(v2)));
  }
  CHECK(a.stats().splits == b.stats().splits);
}

TEST_CASE("a vertex view's pdf(w) is the density its sample() draws with (chi2)", "[estimator]") {
  // The defensive mixture (1 - ε)·p_cache + ε·p_HG of a learned, peaked leaf, against the
  // view's own pdf integrated over a fine (s, t) histogram; and pdf(ω) at each sampled ω equals
  // the sample's pdf (the sample_x / x_pdf pair a renderer's MIS weights rely on). The same
  // for the phase-aware view, whose cache component is the product q_k·Φ(ω_o, ω_k).
  const bool product = GENERATE(false, true);
  radiance_cache<glm::vec3> cache(test_config(16.0));
  const inscatter_estimator<is1_cv2> est(cache, 0.25f, product);
  immediate_recorder<> rec(cache);
  const henyey_greenstein hg(0.6f);
  const glm::vec3 wo = glm::normalize(glm::vec3(0.3f, 0.2f, -0.9f));
  pcg32 rng(9000, 17);
  const glm::vec3 x(0.3f, -0.4f, 0.2f);
  for (int i = 0; i < 100000; ++i) {
    const auto s = est.begin(random_point(rng) * 0.05f + x, wo, hg,
                             {rng.next_float(), rng.next_float(), rng.next_float()});
    est.finish(s, smc_test::field(field_kind::lobe, s.direction()), rec);
  }
  lobe_table table;
  const auto view = product ? est.distribution(x, wo, hg, table) : est.distribution(x, wo, hg);
  REQUIRE_FALSE(view.leaf().uniform());
  REQUIRE(view.product() == product);
  if (product) {  // ε = 0 is raised for the product: the phase function keeps its support
    const inscatter_estimator<is1_cv2> no_defensive(cache, 0.0f, true);
    lobe_table t0;
    CHECK(no_defensive.distribution(x, wo, hg, t0).defensive() == min_product_defensive);
    CHECK(no_defensive.distribution(x, wo, hg).defensive() == 0.0f);
    // importance sampling alone samples the product too; phase sampling (is0) never does
    CHECK(inscatter_estimator<is1_cv0>(cache, 0.25f, true).distribution(x, wo, hg, t0).product());
    CHECK_FALSE(
        inscatter_estimator<is0_cv2>(cache, 0.25f, true).distribution(x, wo, hg, t0).product());
  }
  const grid_shape bins{128, 64};
  std::vector<double> observed(bins.cells(), 0.0);
  const int samples = 1000000;
  std::uint64_t mismatch = 0;
  for (int i = 0; i < samples; ++i) {
    const auto s = view.sample({rng.next_float(), rng.next_float(), rng.next_float()});
    observed[cell_of_direction(s.direction, bins)] += 1.0;
    mismatch += !(std::abs(view.pdf(s.direction) - s.pdf) <= 1e-4f * s.pdf);
  }
  // the mixture's density integrated per bin (the HG or lobe part is smooth)
  double total = 0.0;
  const auto res = smc_test::direction_chi2(
      observed, [&](const glm::vec3& w) { return view.pdf(w); }, bins, total);
  CHECK(std::abs(total - 1.0) <= 2e-3);
  INFO((product ? "product" : "mixture")
       << ": chi2 " << res.statistic << " dof " << res.dof << " pdf mismatches " << mismatch);
  CHECK(res.p_value >= smc_test::test_alpha);
  CHECK(double(mismatch) <= 1e-4 * samples);
}

// A distribution holds a pointer to its phase function: binding a temporary one is refused at
// compile time (it would dangle), for the in-scatter and the ray estimators' distributions and
// vertex_distribution itself.
// Whether E's distribution can be given a phase argument of type P (P: a prvalue; const P&: a named
// phase), at a point (inscatter_estimator) or at a ray segment's continuation (ray_estimator).
template <typename E, typename P, typename = void>
struct views_with : std::false_type {};
template <typename E, typename P>
struct views_with<E, P,
                  std::void_t<decltype(std::declval<const E&>().distribution(
                      glm::vec3(0.0f), glm::vec3(0, 0, 1), std::declval<P>()))>> : std::true_type {
};
template <typename E, typename P, typename = void>
struct ray_views_with : std::false_type {};
template <typename E, typename P>
struct ray_views_with<E, P,
                      std::void_t<decltype(std::declval<const E&>().distribution(
                          std::declval<const typename E::segment&>(), 0u, std::declval<P>()))>>
    : std::true_type {};

TEST_CASE("a distribution of a temporary phase function does not compile", "[estimator]") {
  using V = vertex_distribution<is1_cv2, glm::vec3, isotropic_phase>;
  STATIC_REQUIRE(views_with<inscatter_estimator<is1_cv2>, const isotropic_phase&>::value);
  STATIC_REQUIRE_FALSE(views_with<inscatter_estimator<is1_cv2>, isotropic_phase>::value);
  STATIC_REQUIRE(ray_views_with<ray_estimator<is1_cv2>, const isotropic_phase&>::value);
  STATIC_REQUIRE_FALSE(ray_views_with<ray_estimator<is1_cv2>, isotropic_phase>::value);
  STATIC_REQUIRE(std::is_constructible_v<V, leaf_view<glm::vec3>, const isotropic_phase&,
                                         const glm::vec3&, float>);
  STATIC_REQUIRE_FALSE(
      std::is_constructible_v<V, leaf_view<glm::vec3>, isotropic_phase, const glm::vec3&, float>);
}
