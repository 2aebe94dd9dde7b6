// The surface vertex estimator (smc/surface_estimator.hpp): unbiased for every strategy while
// the cache learns, its view's pdf is the density it samples, the control variate's integral
// is exact (E[g/p] = G), and the control variate lowers the variance.
#include "smc/random.hpp"
#include "smc/surface_estimator.hpp"

#include "fields.hpp"
#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

using namespace smc;
using smc_test::field_kind;

namespace {

const glm::dvec3 kChannelWeights(1.0, 2.0, 3.0);
const glm::vec3 kNormal = glm::normalize(glm::vec3(0.3f, 0.8f, -0.5f));
const glm::vec3 kWo = glm::normalize(glm::vec3(0.1f, 0.7f, 0.4f));

radiance_cache_config test_config() {
  radiance_cache_config c = radiance_cache_config::paper();
  c.threshold = 32.0;
  c.max_depth = 4;
  return c;
}

glm::vec3 near_point(pcg32& rng, const glm::vec3& x, float r) {
  return x + r * (glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f);
}
glm::vec3 next3(pcg32& rng) {
  const float a = rng.next_float(), b = rng.next_float();
  return {a, b, rng.next_float()};
}

// n surface estimates (ρ = 1) near x, the cache learning from them; L noisy with unit mean.
template <typename Strategy>
smc_test::batch_stat run_surface(field_kind f, int n, std::uint64_t seed, float defensive,
                                 const glm::dvec3& exact, double* variance = nullptr,
                                 std::uint32_t max_cv_cells = 512) {
  radiance_cache<glm::vec3> cache(test_config());
  const surface_estimator<Strategy> est(cache, defensive, max_cv_cells);
  immediate_recorder<> rec(cache);
  const surface_lobe lobe{kNormal};
  pcg32 rng(seed, 21);
  smc_test::batch_stat stat(n);
  double sum2 = 0.0;
  for (int i = 0; i < n; ++i) {
    const glm::vec3 x = near_point(rng, glm::vec3(0.2f, -0.3f, 0.1f), 0.1f);
    lobe_table table;
    const auto v = est.distribution(x, kWo, lobe, table);
    const auto s = est.begin(x, v, next3(rng));
    glm::vec3 L(0.0f);
    const float noise = 2.0f * rng.next_float();
    if (s.traced()) {
      L = smc_test::field(f, s.direction()) * noise;
      est.record(s, L, rec);
    }
    const double d = glm::dot(glm::dvec3(est.value(s, L)) - exact, kChannelWeights);
    stat.add(d);
    if (i >= n / 2) sum2 += d * d;  // the learned half
  }
  if (variance) *variance = sum2 / double(n - n / 2);
  return stat;
}

// n estimates of is1_cv2 within r of x, recording f + offset where traced: the cache learns.
void learn(const surface_estimator<is1_cv2>& est, immediate_recorder<>& rec, pcg32& rng,
           const glm::vec3& x, float r, int n, field_kind f, const glm::vec3& offset) {
  const surface_lobe lobe{kNormal};
  for (int i = 0; i < n; ++i) {
    const glm::vec3 p = near_point(rng, x, r);
    lobe_table table;
    const auto v = est.distribution(p, kWo, lobe, table);
    const auto s = est.begin(p, v, next3(rng));
    if (s.traced()) est.record(s, smc_test::field(f, s.direction()) + offset, rec);
  }
}

// An is1_cv2 surface estimator on its own cache, learned from n estimates near x (learn()).
struct learned_surface {
  radiance_cache<glm::vec3> cache{test_config()};
  surface_estimator<is1_cv2> est;
  immediate_recorder<> rec{cache};
  learned_surface(float defensive, pcg32& rng, const glm::vec3& x, int n, field_kind f,
                  const glm::vec3& offset)
      : est(cache, defensive) {
    learn(est, rec, rng, x, 0.05f, n, f, offset);
  }
};

}  // namespace

TEMPLATE_TEST_CASE("surface estimates are unbiased while the cache learns", "[surface]", is0_cv0,
                   is0_cv1, is0_cv2, is1_cv0, is1_cv1, is1_cv2) {
  std::uint64_t seed = 5000;
  const cosine_lobe cosine{kNormal};
  for (field_kind f : {field_kind::smooth, field_kind::lobe, field_kind::hemisphere}) {
    const glm::dvec3 exact = smc_test::exact_integral(f, cosine, kWo);
    for (float defensive : {0.3f, 0.05f}) {
      const auto stat = run_surface<TestType>(f, 100000, seed++, defensive, exact);
      INFO(TestType::name() << " " << smc_test::field_name(f) << " eps " << defensive << ": bias "
                            << stat.mean() << " se " << stat.standard_error());
      CHECK(std::abs(stat.mean()) <= smc_test::batch_stat::z_threshold * stat.standard_error());
    }
  }
}

TEST_CASE("product sampling and the surface control variate each lower the variance", "[surface]") {
  // sampling the cache × the Lambertian factor (the product form) against the cosine alone on
  // the step field, and on the smooth field with multiplicative noise (which no control
  // variate removes) the control variate on top of it.
  const glm::dvec3 exact = smc_test::exact_integral(field_kind::smooth, cosine_lobe{kNormal}, kWo);
  const glm::dvec3 step =
      smc_test::exact_integral(field_kind::hemisphere, cosine_lobe{kNormal}, kWo);
  double v_is0 = 0.0, v_is1 = 0.0, v_cv0 = 0.0, v_cv1 = 0.0, v_cv2 = 0.0;
  run_surface<is0_cv0>(field_kind::hemisphere, 100000, 7, 0.3f, step, &v_is0);
  run_surface<is1_cv0>(field_kind::hemisphere, 100000, 7, 0.3f, step, &v_is1);
  run_surface<is1_cv0>(field_kind::smooth, 100000, 7, 0.3f, exact, &v_cv0);
  run_surface<is1_cv1>(field_kind::smooth, 100000, 7, 0.3f, exact, &v_cv1);
  run_surface<is1_cv2>(field_kind::smooth, 100000, 7, 0.3f, exact, &v_cv2);
  INFO("variance per estimate, step field: is0_cv0 "
       << v_is0 << " is1_cv0 " << v_is1 << "; smooth field: is1 cv0 " << v_cv0 << " cv1 " << v_cv1
       << " cv2 " << v_cv2);
  CHECK(v_is1 < 0.5 * v_is0);
  CHECK(v_cv1 < 0.9 * v_cv0);
  CHECK(v_cv2 < 0.9 * v_cv0);
}

TEST_CASE("a surface distribution spends no cache sample on cells centred below the surface",
          "[surface]") {
  const surface_lobe lobe{kNormal};
  const glm::vec3 x(0.3f, -0.4f, 0.2f);
  pcg32 rng(77, 5);
  const learned_surface l(0.25f, rng, x, 50000, field_kind::smooth, glm::vec3(1.0f));
  const auto& est = l.est;
  lobe_table table;
  const auto view = est.distribution(x, kWo, lobe, table);
  REQUIRE_FALSE(view.leaf().uniform());
  REQUIRE(view.defensive() == 0.25f);
  // u.x ≥ ε: the product component only
  std::uint64_t below = 0;
  for (int i = 0; i < 100000; ++i) {
    const glm::vec3 u(0.25f + 0.75f * rng.next_float(), rng.next_float(), rng.next_float());
    const auto d = view.sample(u);
    const glm::vec2 centre = sample_cell_st(d.cell, view.leaf().shape(), glm::vec2(0.5f));
    below += !(glm::dot(kNormal, st_to_direction(centre)) > 0.0f);
  }
  CHECK(below == 0);
}

TEST_CASE(
    "a surface distribution's pdf(w) is the density its sample() draws with, and g/p has mean G",
    "[surface]") {
  const surface_lobe lobe{kNormal};
  const glm::vec3 x(0.3f, -0.4f, 0.2f);
  pcg32 rng(9100, 3);
  const learned_surface l(0.25f, rng, x, 100000, field_kind::lobe, glm::vec3(0.0f));
  const auto& est = l.est;
  lobe_table table;
  const auto view = est.distribution(x, kWo, lobe, table);
  REQUIRE_FALSE(view.leaf().uniform());
  const glm::vec3 G = view.integral();
  const grid_shape bins{128, 64};
  std::vector<double> observed(bins.cells(), 0.0);
  const int samples = 1000000;
  std::uint64_t mismatch = 0;
  smc_test::batch_stat ratio(samples);  // g/p - G, per channel-weighted sum
  for (int i = 0; i < samples; ++i) {
    const auto s = est.begin(x, view, next3(rng));
    observed[cell_of_direction(s.direction(), bins)] += 1.0;
    mismatch += !(std::abs(view.pdf(s.direction()) - s.pdf) <= 1e-4f * s.pdf);
    ratio.add(glm::dot(glm::dvec3(s.g) / double(s.pdf) - glm::dvec3(G), kChannelWeights));
  }
  // the mixture's density integrated per bin (the HG or lobe part is smooth)
  double total = 0.0;
  const auto res = smc_test::direction_chi2(
      observed, [&](const glm::vec3& w) { return view.pdf(w); }, bins, total);
  CHECK(std::abs(total - 1.0) <= 2e-3);
  INFO("chi2 " << res.statistic << " dof " << res.dof << " pdf mismatches " << mismatch
               << "; E[g/p] - G = " << ratio.mean() << " se " << ratio.standard_error());
  CHECK(res.p_value >= smc_test::test_alpha);
  CHECK(double(mismatch) <= 1e-4 * samples);
  CHECK(std::abs(ratio.mean()) <= smc_test::batch_stat::z_threshold * ratio.standard_error());
  CHECK(glm::dot(glm::dvec3(G), kChannelWeights) > 0.0);
}

TEST_CASE("a leaf too fine for the surface table uses no control variate, unbiased", "[surface]") {
  // at most 4 cells tabulated: the learned leaves (8 cells and more) get G = g = 0
  radiance_cache<glm::vec3> cache(test_config());
  const surface_estimator<is1_cv2> est(cache, 0.3f, /*max_cv_cells=*/4);
  immediate_recorder<> rec(cache);
  const surface_lobe lobe{kNormal};
  pcg32 rng(4, 4);
  for (int i = 0; i < 20000; ++i) {
    const glm::vec3 x = near_point(rng, glm::vec3(0.2f, -0.3f, 0.1f), 0.1f);
    lobe_table table;
    const auto v = est.distribution(x, kWo, lobe, table);
    const auto s = est.begin(x, v, next3(rng));
    if (s.traced()) est.record(s, smc_test::field(field_kind::smooth, s.direction()), rec);
  }
  lobe_table table;
  const auto v = est.distribution(glm::vec3(0.2f, -0.3f, 0.1f), kWo, lobe, table);
  REQUIRE(v.leaf().shape().cells() > 4);
  CHECK(v.form() == vertex_form::lobe);
  CHECK(v.integral() == glm::vec3(0.0f));
  const auto s = est.begin(glm::vec3(0.2f, -0.3f, 0.1f), v, next3(rng));
  CHECK(s.g == glm::vec3(0.0f));
  const glm::dvec3 exact = smc_test::exact_integral(field_kind::smooth, cosine_lobe{kNormal}, kWo);
  const auto stat = run_surface<is1_cv2>(field_kind::smooth, 100000, 77, 0.3f, exact, nullptr, 4);
  INFO("bias " << stat.mean() << " se " << stat.standard_error());
  CHECK(std::abs(stat.mean()) <= smc_test::batch_stat::z_threshold * stat.standard_error());
}

TEST_CASE(
    "a surface distribution's G sums every cell centred above the surface, whatever the normal",
    "[surface]") {
  // G of the product form against the brute-force sum over all cells, for normals all over the
  // sphere (the poles and the equator included), on caches learned to different depths (coarse
  // and fine leaf shapes).
  pcg32 rng(31, 7);
  std::vector<glm::vec3> normals = {{0, 0, 1}, {0, 0, -1}, {1, 0, 0}, {0, -1, 0}};
  for (int i = 0; i < 2000; ++i)
    normals.push_back(sample_uniform_sphere({rng.next_float(), rng.next_float()}));
  float worst = 0.0f;
  std::vector<std::uint32_t> widths;
  for (int records : {50, 3000, 40000}) {
    radiance_cache<glm::vec3> cache(test_config());
    const surface_estimator<is1_cv2> est(cache, 0.3f);
    immediate_recorder<> rec(cache);
    const surface_lobe learn{kNormal};
    for (int i = 0; i < records; ++i) {
      const glm::vec3 x = near_point(rng, glm::vec3(0.0f), 0.9f);
      lobe_table table;
      const auto v = est.distribution(x, kWo, learn, table);
      const auto s = est.begin(x, v, next3(rng));
      est.record(s, smc_test::field(field_kind::smooth, s.direction()), rec);
    }
    for (const glm::vec3& n : normals) {
      const glm::vec3 x = near_point(rng, glm::vec3(0.0f), 0.9f);
      const surface_lobe lobe{n};
      lobe_table table;
      const auto v = est.distribution(x, n, lobe, table);
      const grid_shape g = v.leaf().shape();
      if (std::find(widths.begin(), widths.end(), g.width) == widths.end())
        widths.push_back(g.width);
      glm::dvec3 brute(0.0);
      for (std::uint32_t k = 0; k < g.cells(); ++k) {
        const float c = glm::dot(n, st_to_direction(sample_cell_st(k, g, glm::vec2(0.5f))));
        if (c > 0.0f) brute += glm::dvec3(v.leaf().coefficient(k)) * double(c);
      }
      brute *= 4.0 / double(g.cells());
      const glm::dvec3 G(v.integral());
      smc_test::keep_worst(worst, float(glm::length(G - brute) / (1e-6 + glm::length(brute))));
    }
  }
  INFO("worst relative difference " << worst << " over " << widths.size() << " grid widths");
  CHECK(widths.size() >= 2);
  CHECK(worst <= 1e-5f);
}
