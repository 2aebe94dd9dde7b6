#include "smc/radiance_cache.hpp"
#include "smc/random.hpp"

#include "allocation_counter.hpp"

#include <catch2/catch.hpp>

#include <glm/geometric.hpp>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <utility>

using namespace smc;

namespace {
glm::vec3 uniform_sphere(pcg32& rng) {
  return st_to_direction({rng.next_float(), rng.next_float()});
}
glm::vec3 random_point(pcg32& rng) {
  return glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
}
glm::vec3 field(const glm::vec3& w) { return glm::vec3(1.0f + 0.5f * w.x, 0.5f + w.z * w.z, 0.2f); }

// Positions crowded toward the (-1, -1, -1) corner, as a camera's view would crowd them, so
// that some leaves get deep.
glm::vec3 clustered_point(pcg32& rng) {
  auto c = [&] {
    const float u = rng.next_float();
    return -1.0f + 2.0f * u * u * u * u;
  };
  return {c(), c(), c()};
}

// Records n random (x, ω, L) with cv2.
void feed(radiance_cache<glm::vec3>& cache, pcg32& rng, int n, bool clustered = false) {
  for (int i = 0; i < n; ++i) {
    const glm::vec3 w = uniform_sphere(rng);
    const glm::vec3 x = clustered ? clustered_point(rng) : random_point(rng);
    cache.record<cv_order::linear>(x, w, field(w) * (0.5f + rng.next_float()));
  }
}

// The paper's coupled 5D split at every depth (these tests follow its shapes and counts).
radiance_cache_config config(double threshold, std::uint32_t depth = 8,
                             std::size_t budget = std::size_t(1) << 30) {
  radiance_cache_config c = radiance_cache_config::paper();
  c.threshold = threshold;
  c.max_depth = depth;
  c.memory_budget = budget;
  return c;
}

// Allocations an empty cache's constructor makes (the target of the move assignment).
std::uint64_t g_allocations_of_fresh_cache() {
  const std::uint64_t a = g_allocations.load();
  radiance_cache<glm::vec3> fresh(config(32));
  return g_allocations.load() - a;
}
}  // namespace

TEST_CASE("the cache starts as one node with a 2x1 cache", "[radiance_cache]") {
  radiance_cache<glm::vec3> cache(config(64));
  const auto s = cache.stats();
  CHECK(s.nodes == 1);
  CHECK(s.leaves == 1);
  CHECK(s.cells == 2);
  CHECK(s.depth == 0);
  CHECK(cache.leaf(cache.leaf_at({0, 0, 0})).shape() == grid_shape{2, 1});
  // §4.3: the unrefined root samples uniformly, whatever its cells learned
  cache.record<cv_order::none>({0, 0, 0}, {1, 0.01f, 0}, glm::vec3(5.0f));
  cache.record<cv_order::none>({0, 0, 0}, {-1, -0.01f, 0}, glm::vec3(0.001f));
  CHECK(cache.leaf(0).pdf_coefficients_positive());
  CHECK(cache.leaf(0).uses_uniform_pdf());
  CHECK(cache.leaf(0).pdf({-1, -0.01f, 0}) == Approx(inv_four_pi));
}

TEST_CASE("the root is blocked until both of its cells have q > 0", "[radiance_cache]") {
  radiance_cache<glm::vec3> cache(config(4));
  // 100 records, all in column 0 (x > 0 hemisphere of φ near 0): mean counter 50 ≥ T
  for (int i = 0; i < 100; ++i)
    cache.record<cv_order::none>({0, 0, 0}, {1, 0.01f, 0}, glm::vec3(1.0f));
  CHECK(cache.stats().splits == 0);
  CHECK(cache.leaf(0).mean_counter() >= 4.0);
  cache.record<cv_order::none>({0, 0, 0}, {-1, -0.01f, 0}, glm::vec3(1.0f));  // column 1
  CHECK(cache.stats().splits == 1);
  CHECK(cache.stats().leaves == 8);
}

TEST_CASE("a split doubles the resolution, copies, and divides counters by 32",
          "[radiance_cache]") {
  radiance_cache<glm::vec3> cache(config(200));
  pcg32 rng(1, 1);
  // fill the root just below the threshold
  while (cache.leaf(0).mean_counter() < 199.0 || !cache.leaf(0).pdf_coefficients_positive()) {
    const glm::vec3 w = uniform_sphere(rng);
    cache.record<cv_order::linear>({0.1f, 0.1f, 0.1f}, w, field(w));
  }
  const auto before = cache.leaf(0);
  REQUIRE(cache.stats().splits == 0);
  // one more record in the cell with the largest counter triggers the split
  while (cache.stats().splits == 0) {
    const glm::vec3 w = uniform_sphere(rng);
    cache.record<cv_order::linear>({0.1f, 0.1f, 0.1f}, w, field(w));
  }
  const auto s = cache.stats();
  CHECK(s.leaves == 8);
  CHECK(s.nodes == 9);
  CHECK(s.cells == 8 * 8);
  for (std::uint32_t n = 1; n <= 8; ++n) {
    const auto& c = cache.leaf(n);
    CHECK(c.shape() == grid_shape{4, 2});
    for (std::uint32_t k = 0; k < c.cells(); ++k) {
      CHECK(c.counter(k) >= 1);
      // cell (i, j) of the 4 × 2 copy comes from cell (i/2, j/2) = i/2 of the 2 × 1 parent;
      // the record that triggered the split may have added one to a parent counter
      const std::uint32_t parent = (k % 4) / 2;
      CHECK(c.counter(k) >= std::max<std::uint32_t>(1, before.counter(parent) / 32));
      CHECK(c.counter(k) <= std::max<std::uint32_t>(1, (before.counter(parent) + 1) / 32));
    }
    // the pdf is inherited: positive everywhere
    CHECK_FALSE(c.uses_uniform_pdf());
  }
}

TEST_CASE("refinement bookkeeping over thousands of splits", "[radiance_cache]") {
  radiance_cache<glm::vec3> cache(config(1, 5));
  pcg32 rng(2, 2);
  feed(cache, rng, 1000000, true);
  const auto s = cache.stats();
  INFO("splits " << s.splits << " leaves " << s.leaves << " cells " << s.cells);
  CHECK(s.splits >= 1000);
  CHECK(s.leaves == 7 * s.splits + 1);
  CHECK(s.nodes == 8 * s.splits + 1);
  CHECK(s.depth <= 5);
  CHECK(s.refused_depth > 0);
  std::uint64_t cells = 0;
  bool all_positive = true, shapes_match_depth = true;
  cache.tree().for_each_leaf([&](std::uint32_t n, const directional_cache<glm::vec3>& c) {
    cells += c.cells();
    const std::uint32_t d = cache.tree().depth(n);
    shapes_match_depth &= c.shape() == grid_shape{2u << d, 1u << d};
    all_positive &= !c.uses_uniform_pdf();
    for (std::uint32_t k = 0; k < c.cells(); ++k) all_positive &= c.cell_pdf(k) > 0.0f;
  });
  CHECK(cells == s.cells);
  CHECK(shapes_match_depth);
  CHECK(all_positive);  // inheritance: every pdf > 0 everywhere
  CHECK(s.records == 1000000);
  CHECK(s.rejected_records == 0);
}

TEST_CASE("max depth and memory budget hold, refusals are counted", "[radiance_cache]") {
  pcg32 rng(3, 3);
  SECTION("depth") {
    radiance_cache<glm::vec3> cache(config(4, 2));
    feed(cache, rng, 200000);
    CHECK(cache.stats().depth == 2);
    CHECK(cache.stats().refused_depth > 0);
  }
  SECTION("depth 0 never splits") {
    radiance_cache<glm::vec3> cache(config(4, 0));
    feed(cache, rng, 10000);
    CHECK(cache.stats().nodes == 1);
    CHECK(cache.stats().refused_depth > 0);
  }
  SECTION("budget") {
    const std::size_t budget = 200 * 1024;
    radiance_cache<glm::vec3> cache(config(4, 8, budget));
    feed(cache, rng, 300000);
    const auto s = cache.stats();
    INFO("bytes " << s.bytes << " of " << budget << ", splits " << s.splits);
    CHECK(s.bytes <= budget);
    CHECK(s.refused_budget > 0);
    CHECK(s.splits > 0);
    // and it keeps working: records still land, estimates stay finite
    const auto records = s.records;
    feed(cache, rng, 1000);
    CHECK(cache.stats().records == records + 1000);
    CHECK(cache.stats().bytes <= budget);
  }
}

TEST_CASE("bytes per cell for RGB float stay under 24", "[radiance_cache]") {
  radiance_cache<glm::vec3> cache(config(16, 5));
  pcg32 rng(4, 4);
  feed(cache, rng, 600000, true);
  const auto s = cache.stats();
  const double per_cell = double(s.bytes) / double(s.cells);
  INFO("bytes " << s.bytes << " cells " << s.cells << " B/cell " << per_cell);
  CHECK(s.cells >= 100000);
  CHECK(per_cell < 24.0);
}

TEST_CASE("bad positions and radiance are rejected or clamped, and counted", "[radiance_cache]") {
  radiance_cache<glm::vec3> cache(config(64));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  CHECK_FALSE(cache.record<cv_order::linear>({nan, 0, 0}, {0, 0, 1}, glm::vec3(1.0f)));
  CHECK_FALSE(cache.record<cv_order::linear>({0, 0, 0}, {0, 0, 1}, glm::vec3(nan)));
  CHECK_FALSE(cache.record<cv_order::linear>({0, 0, 0}, {0, 0, 0}, glm::vec3(1.0f)));
  CHECK(cache.record<cv_order::linear>({7, 0, 0}, {0, 0, 1}, glm::vec3(1.0f)));  // clamped
  const auto s = cache.stats();
  CHECK(s.rejected_records == 3);
  CHECK(s.records == 1);
  CHECK(s.outside_points >= 1);
}

TEST_CASE("invalid configurations throw with a clear message", "[radiance_cache]") {
  radiance_cache_config c;
  c.threshold = 0.0;
  CHECK_THROWS_WITH(radiance_cache<glm::vec3>(c), Catch::Contains("threshold"));
  c = {};
  c.threshold = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH(radiance_cache<glm::vec3>(c), Catch::Contains("threshold"));
  c = {};
  c.bounds = {{1, 1, 1}, {-1, -1, -1}};
  CHECK_THROWS_WITH(radiance_cache<glm::vec3>(c), Catch::Contains("bounds"));
  c = {};
  c.max_depth = 100;
  CHECK_THROWS_WITH(radiance_cache<glm::vec3>(c), Catch::Contains("max_depth"));
  c = {};
  c.memory_budget = 0;
  CHECK_THROWS_WITH(radiance_cache<glm::vec3>(c), Catch::Contains("memory_budget"));
  c = {};
  c.memory_budget = 16;
  CHECK_THROWS_WITH(radiance_cache<glm::vec3>(c), Catch::Contains("memory_budget"));
}

TEST_CASE("moving a cache allocates nothing and keeps its snapshot valid", "[radiance_cache]") {
  pcg32 rng(70, 1);
  radiance_cache<glm::vec3> cache(config(32));
  feed(cache, rng, 40000, true);
  REQUIRE(cache.stats().splits > 10);
  const auto before = cache.stats();
  const std::uint64_t n0 = g_allocations.load();
  radiance_cache<glm::vec3> moved(std::move(cache));  // construction
  radiance_cache<glm::vec3> target(config(32));
  const std::uint64_t n1 = g_allocations.load();
  target = std::move(moved);  // assignment
  const std::uint64_t n2 = g_allocations.load();
  if (SMC_TEST_COUNTS_ALLOCATIONS) {
    CHECK(n1 - n0 == g_allocations_of_fresh_cache());
    CHECK(n2 == n1);
  }
  CHECK(target.stats().nodes == before.nodes);
  CHECK(target.stats().bytes == before.bytes);
  // the snapshot still points at the moved leaves: queries through it agree with the leaves
  for (int i = 0; i < 2000; ++i) {
    const glm::vec3 x = clustered_point(rng);
    const auto v = target.view(x);
    const auto& leaf = target.leaf(v.node());
    REQUIRE(target.is_leaf(v.node()));
    CHECK(v.mean() == leaf.mean());
    const glm::vec3 w = uniform_sphere(rng);
    CHECK(v.pdf(w) == leaf.pdf(w));
    CHECK(v.cached_radiance<cv_order::linear>(w) == leaf.cached_radiance(w));
  }
  // and a copy rebuilds its own
  const radiance_cache<glm::vec3> copy = target;
  const glm::vec3 x(0.1f, -0.2f, 0.3f);
  CHECK(&copy.view(x).mean() != &target.view(x).mean());
  CHECK(copy.view(x).mean() == target.view(x).mean());
}

TEST_CASE("the snapshot agrees with the octree and the leaves", "[radiance_cache]") {
  pcg32 rng(71, 1);
  radiance_cache<glm::vec3> cache(config(32, 6));
  feed(cache, rng, 60000, true);
  REQUIRE(cache.stats().depth >= 3);
  const auto& snap = cache.snapshot();
  for (int i = 0; i < 20000; ++i) {
    const glm::vec3 x = clustered_point(rng);
    const std::uint32_t n = snap.locate(x);
    REQUIRE(snap.is_leaf(n));
    // the grid start and the descent agree with the octree (away from a splitting plane by
    // more than float rounding, which these random points are)
    CHECK(n == cache.tree().locate(x).leaf);
    CHECK(snap.mean(n) == cache.leaf(n).mean());
    for (std::uint32_t level = 0; level < 4; ++level) {
      const std::uint32_t m = snap.locate(x, level);
      CHECK(m == cache.tree().locate_at_level(x, level));
    }
  }
  // an inner node's G is the mean of its children's
  for (std::uint32_t n = 0; n < cache.tree().node_count(); ++n) {
    if (cache.tree().is_leaf(n)) continue;
    glm::dvec3 sum(0.0);
    for (std::uint32_t c = 0; c < 8; ++c)
      sum += glm::dvec3(snap.mean(cache.tree().at(n).first_child + c));
    CHECK(glm::length(glm::dvec3(snap.mean(n)) - sum / 8.0) <= 1e-6 * (1.0 + glm::length(sum)));
  }
  // immediate records keep it current: a refreshed snapshot equals a rebuilt one
  feed(cache, rng, 5000, true);
  const radiance_cache<glm::vec3> rebuilt = cache;  // a copy rebuilds from scratch
  for (int i = 0; i < 5000; ++i) {
    const glm::vec3 x = clustered_point(rng);
    const std::uint32_t n = cache.snapshot().locate(x);
    CHECK(cache.snapshot().mean(n) == rebuilt.snapshot().mean(n));
    CHECK(cache.snapshot().summary(n).residual_m2 == rebuilt.snapshot().summary(n).residual_m2);
    const std::uint32_t p = cache.tree().at(n).parent;
    CHECK(glm::length(cache.snapshot().mean(p) - rebuilt.snapshot().mean(p)) <=
          1e-6f * (1.0f + glm::length(rebuilt.snapshot().mean(p))));
  }
}

TEST_CASE("the snapshot's grid agrees with the octree for bounds that are not dyadic",
          "[radiance_cache]") {
  radiance_cache_config c = config(24, 6);
  c.bounds = {glm::vec3(-1.3f, 0.1f, -5.0f), glm::vec3(2.7f, 0.35f, 5.0f)};
  radiance_cache<glm::vec3> cache(c);
  pcg32 rng(72, 1);
  auto point = [&] {
    return c.bounds.lower +
           glm::vec3(rng.next_float(), rng.next_float() * rng.next_float(), rng.next_float()) *
               c.bounds.extent();
  };
  for (int i = 0; i < 60000; ++i) {
    const glm::vec3 w = uniform_sphere(rng);
    cache.record<cv_order::linear>(point(), w, field(w));
  }
  REQUIRE(cache.stats().depth >= 3);
  std::uint64_t differ = 0;
  for (int i = 0; i < 20000; ++i) {
    const glm::vec3 x = point();
    differ += cache.snapshot().locate(x) != cache.tree().locate(x).leaf;
  }
  // only points within float rounding of a splitting plane may go either way
  CHECK(differ <= 2);
}
