// Bad input at the estimator level (docs/robustness.md): huge radiance, degenerate directions
// and positions, extreme configurations. Nothing crashes, nothing non-finite gets in or out.
#include "smc/estimator.hpp"
#include "smc/random.hpp"

#include "fields.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

using namespace smc;

namespace {
const float kNaN = std::numeric_limits<float>::quiet_NaN();
const float kInf = std::numeric_limits<float>::infinity();
bool finite3(const glm::vec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

bool cache_is_finite(const radiance_cache<glm::vec3>& cache) {
  bool ok = true;
  cache.tree().for_each_leaf([&](std::uint32_t, const directional_cache<glm::vec3>& leaf) {
    ok &= finite3(leaf.mean()) && std::isfinite(leaf.pdf_coefficients().total());
    for (std::uint32_t k = 0; k < leaf.cells(); ++k)
      ok &= finite3(leaf.coefficient(k)) && std::isfinite(leaf.pdf_coefficient(k));
  });
  return ok;
}
radiance_cache_config small_config() {
  radiance_cache_config c;
  c.threshold = 8.0;
  c.max_depth = 3;
  return c;
}
}  // namespace

TEST_CASE("huge finite radiance: finite estimates and a finite cache", "[robustness]") {
  radiance_cache<glm::vec3> cache(small_config());
  const inscatter_estimator<is1_cv2> est(cache);
  const step_estimator<is1_cv2> step(cache);
  immediate_recorder<> rec(cache);
  const henyey_greenstein hg(0.5f);
  pcg32 rng(1, 1);
  for (int i = 0; i < 20000; ++i) {
    const glm::vec3 x =
        glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
    const float big = (i % 3 == 0 ? 1e38f : (i % 3 == 1 ? -1e38f : 3.4e38f));
    const auto s =
        est.begin(x, {0, 0, 1}, hg, {rng.next_float(), rng.next_float(), rng.next_float()});
    REQUIRE(finite3(est.finish(s, glm::vec3(big, -big, 1.0f), rec)));
    const auto t =
        step.begin(x, {1, 0, 0}, 0.5f, 0.4f, hg,
                   {rng.next_float(), rng.next_float(), rng.next_float(), rng.next_float()});
    REQUIRE(finite3(step.finish(t, glm::vec3(-big, big, 0.5f), rec)));
  }
  CHECK(cache.stats().splits > 0);
  CHECK(cache.stats().rejected_records == 0);  // huge but finite: kept
  CHECK(cache_is_finite(cache));
}

TEST_CASE("degenerate directions are normalised or rejected, never out of range", "[robustness]") {
  radiance_cache<glm::vec3> cache(small_config());
  const inscatter_estimator<is1_cv2> est(cache);
  immediate_recorder<> rec(cache);
  const henyey_greenstein hg(0.3f);
  // non-unit ω_o: the same estimate as the normalised direction
  const glm::vec3 w = glm::normalize(glm::vec3(0.3f, -0.2f, 0.9f));
  const auto a = est.begin({0, 0, 0}, w, hg, {0.4f, 0.6f, 0.5f});
  for (float scale : {1e-3f, 1e3f, 1.000001f}) {
    const auto b = est.begin({0, 0, 0}, w * scale, hg, {0.4f, 0.6f, 0.5f});
    CHECK(glm::length(b.wi - a.wi) <= 1e-5f);
    CHECK(std::abs(b.pdf - a.pdf) <= 1e-4f * a.pdf);
  }
  // zero or NaN ω_o: +z, finite results
  for (const glm::vec3 bad : {glm::vec3(0.0f), glm::vec3(kNaN, 0, 1), glm::vec3(kInf, 0, 0)}) {
    const auto s = est.begin({0, 0, 0}, bad, hg, {0.4f, 0.6f, 0.5f});
    CHECK(finite3(s.wi));
    CHECK(std::isfinite(s.pdf));
    CHECK(s.pdf > 0.0f);
    CHECK(finite3(est.finish(s, glm::vec3(1.0f), rec)));
  }
  // records with zero or NaN directions are rejected and counted
  const auto before = cache.stats().rejected_records;
  CHECK_FALSE(cache.record<cv_order::linear>({0, 0, 0}, glm::vec3(0.0f), glm::vec3(1.0f)));
  CHECK_FALSE(cache.record<cv_order::linear>({0, 0, 0}, glm::vec3(kNaN), glm::vec3(1.0f)));
  CHECK(cache.record<cv_order::linear>({0, 0, 0}, glm::vec3(1e-3f, 0, 0), glm::vec3(1.0f)));
  CHECK(cache.record<cv_order::linear>({0, 0, 0}, glm::vec3(0, 1e3f, 0), glm::vec3(1.0f)));
  CHECK(cache.stats().rejected_records == before + 2);
  CHECK(cache_is_finite(cache));
}

TEST_CASE("positions outside, on faces and corners, and NaN", "[robustness]") {
  radiance_cache<glm::vec3> cache(small_config());
  const inscatter_estimator<is1_cv2> est(cache);
  immediate_recorder<> rec(cache);
  const isotropic_phase iso;
  pcg32 rng(2, 2);
  for (int i = 0; i < 30000; ++i) {  // refine first
    const glm::vec3 x =
        glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
    const auto s =
        est.begin(x, {0, 0, 1}, iso, {rng.next_float(), rng.next_float(), rng.next_float()});
    est.finish(s, smc_test::field(smc_test::field_kind::smooth, s.direction()), rec);
  }
  REQUIRE(cache.stats().splits > 0);
  const auto outside_before = cache.stats().outside_points;
  const glm::vec3 points[] = {{1, 1, 1},        {-1, -1, -1},   {1, 0, 0},  {0, -1, 0.5f},
                              {0, 0, 0},        {5, 0, 0},      {-7, 9, 2}, {kNaN, 0, 0},
                              {kInf, -kInf, 0}, {0, kNaN, kInf}};
  int outside = 0;
  for (const glm::vec3& x : points) {
    const bool out = !(x.x >= -1 && x.x <= 1 && x.y >= -1 && x.y <= 1 && x.z >= -1 && x.z <= 1);
    outside += out;
    const auto s = est.begin(x, {0, 0, 1}, iso, {0.3f, 0.3f, 0.3f});
    REQUIRE(s.hint);
    CHECK(cache.is_leaf(s.hint->leaf));
    CHECK(finite3(est.value(s, glm::vec3(1.0f))));
  }
  CHECK(cache.stats().outside_points == outside_before + std::uint64_t(outside));
  // records: outside points are clamped (kept), NaN positions rejected
  const auto rejected = cache.stats().rejected_records;
  CHECK(cache.record<cv_order::linear>({5, 0, 0}, {0, 0, 1}, glm::vec3(1.0f)));
  CHECK_FALSE(cache.record<cv_order::linear>({kNaN, 0, 0}, {0, 0, 1}, glm::vec3(1.0f)));
  CHECK_FALSE(cache.record<cv_order::linear>({kInf, 0, 0}, {0, 0, 1}, glm::vec3(1.0f)));
  CHECK(cache.stats().rejected_records == rejected + 2);
  // an estimate begun at a NaN position: its record is rejected by either recorder, though its
  // query was clamped into a leaf and carries that leaf's hint
  const auto s = est.begin({kNaN, 0, 0}, {0, 0, 1}, iso, {0.3f, 0.3f, 0.3f});
  REQUIRE(s.hint);
  const auto records = cache.stats().records;
  est.finish(s, glm::vec3(1.0f), rec);
  CHECK(cache.stats().records == records);
  CHECK(cache.stats().rejected_records == rejected + 3);
  std::vector<staged_recorder<glm::vec3>> staged(1, staged_recorder<glm::vec3>(cache));
  staged[0].begin_path(0);
  est.finish(s, glm::vec3(1.0f), staged[0]);
  CHECK(staged[0].records().empty());
  CHECK(staged[0].rejected() == 1);
}

TEST_CASE("extreme but valid configurations", "[robustness]") {
  radiance_cache_config c;
  c.threshold = 1e12;  // never refines
  radiance_cache<glm::vec3> never(c);
  pcg32 rng(3, 3);
  for (int i = 0; i < 10000; ++i)
    never.record<cv_order::linear>({0, 0, 0}, st_to_direction({rng.next_float(), rng.next_float()}),
                                   glm::vec3(1.0f));
  CHECK(never.stats().nodes == 1);
  c = {};
  c.max_depth = 12;  // the largest allowed
  CHECK_NOTHROW(radiance_cache<glm::vec3>(c));
  c.bounds = {{-1e30f, -1e30f, -1e30f}, {1e30f, 1e30f, 1e30f}};  // huge but finite
  radiance_cache<glm::vec3> huge(c);
  CHECK(huge.record<cv_order::linear>({1e29f, 0, 0}, {0, 0, 1}, glm::vec3(1.0f)));
}
