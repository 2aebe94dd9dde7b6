#include "smc/directional_cache.hpp"
#include "smc/random.hpp"

#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <glm/geometric.hpp>

#include <cmath>
#include <limits>
#include <vector>

using namespace smc;

namespace {
glm::vec3 uniform_sphere(pcg32& rng) {
  const float z = 1.0f - 2.0f * rng.next_float();
  const float r = std::sqrt(std::max(0.0f, 1.0f - z * z));
  const float phi = two_pi * rng.next_float();
  return {r * std::cos(phi), r * std::sin(phi), z};
}

glm::vec3 cell_centre_direction(std::uint32_t k, grid_shape g) {
  return st_to_direction(sample_cell_st(k, g, {0.5f, 0.5f}));
}

// A sharp lobe around mu: exp(k (w·mu - 1)), coloured.
glm::vec3 lobe(const glm::vec3& w) {
  const glm::vec3 mu = glm::normalize(glm::vec3(0.3f, -0.5f, 0.8f));
  const float v = std::exp(40.0f * (glm::dot(w, mu) - 1.0f));
  return glm::vec3(2.0f, 1.0f, 0.5f) * v + glm::vec3(0.01f);
}

// A cache with random q (one cv0 record per cell sets q = |L| exactly).
directional_cache<glm::vec3> random_cache(grid_shape g, pcg32& rng) {
  directional_cache<glm::vec3> cache(g);
  for (std::uint32_t k = 0; k < g.cells(); ++k) {
    const float v = 0.02f + std::pow(rng.next_float(), 4.0f);
    cache.record<cv_order::none>(cell_centre_direction(k, g), glm::vec3(v, -v, 2.0f * v));
  }
  return cache;
}

// A cache that learned the lobe through two refinements (peaked q).
directional_cache<glm::vec3> learned_cache(pcg32& rng) {
  directional_cache<glm::vec3> cache({2, 1});
  for (int round = 0; round < 4; ++round) {
    for (int n = 0; n < 50000; ++n) {
      const glm::vec3 w = uniform_sphere(rng);
      cache.record<cv_order::linear>(w, lobe(w) * (0.5f + rng.next_float()));
    }
    if (round < 3) {
      cache.refine();
      cache.divide_counters(32);
    }
  }
  return cache;
}

// χ² of samples against the pdf integrated per bin, on bins that split every cell in 2 × 2
// (the pdf is constant per bin, so the integral is exact: pdf(centre) × bin solid angle).
smc_test::chi2_result samples_follow_pdf(const directional_cache<glm::vec3>& cache, pcg32& rng,
                                         int samples, double* pdf_mismatch_fraction) {
  const grid_shape bins{2 * cache.shape().width, 2 * cache.shape().height};
  std::vector<double> observed(bins.cells(), 0.0), expected(bins.cells());
  // sample()'s pdf is the drawn cell's; pdf(ω) agrees but for directions within float
  // rounding of a cell edge, which st → ω → st can move across it
  std::uint64_t mismatches = 0;
  for (int n = 0; n < samples; ++n) {
    const auto s = cache.sample({rng.next_float(), rng.next_float(), rng.next_float()});
    observed[cell_of_direction(s.direction, bins)] += 1.0;
    mismatches += std::uint64_t(!(std::abs(cache.pdf(s.direction) - s.pdf) <= 1e-5f * s.pdf));
  }
  *pdf_mismatch_fraction = double(mismatches) / samples;
  double total = 0.0;
  for (std::uint32_t b = 0; b < bins.cells(); ++b) {
    expected[b] = double(cache.pdf(cell_centre_direction(b, bins))) * bins.cell_solid_angle();
    total += expected[b];
  }
  for (auto& e : expected) e *= samples;
  CHECK(std::abs(total - 1.0) <= 1e-5);
  return smc_test::chi2_test(observed, expected);
}
}  // namespace

TEST_CASE("samples follow pdf() for random q (chi2 over an (s, t) histogram)",
          "[directional_cache]") {
  pcg32 rng(31, 1);
  for (grid_shape g : {grid_shape{2, 1}, grid_shape{4, 2}, grid_shape{16, 8}, grid_shape{32, 16}}) {
    const auto cache = random_cache(g, rng);
    REQUIRE_FALSE(cache.uses_uniform_pdf());
    double mismatch = 0.0;
    const auto res = samples_follow_pdf(cache, rng, 400000, &mismatch);
    INFO(g.width << "x" << g.height << " chi2 " << res.statistic << " dof " << res.dof
                 << " mismatch " << mismatch);
    CHECK(res.impossible == 0);
    CHECK(res.p_value >= smc_test::test_alpha);
    CHECK(mismatch <= 1e-4);
  }
}

TEST_CASE("samples follow pdf() for a learned, peaked q", "[directional_cache]") {
  pcg32 rng(32, 2);
  const auto cache = learned_cache(rng);
  REQUIRE(cache.shape() == grid_shape{16, 8});
  REQUIRE_FALSE(cache.uses_uniform_pdf());
  // the learned PDF is peaked: the largest cell has much more than its share
  float peak = 0.0f;
  for (std::uint32_t k = 0; k < cache.cells(); ++k) peak = std::max(peak, cache.cell_pdf(k));
  CHECK(peak * four_pi >= 10.0f);
  double mismatch = 0.0;
  const auto res = samples_follow_pdf(cache, rng, 400000, &mismatch);
  INFO("chi2 " << res.statistic << " dof " << res.dof);
  CHECK(res.impossible == 0);
  CHECK(res.p_value >= smc_test::test_alpha);
  CHECK(mismatch <= 1e-4);
}

TEST_CASE("2^15 cells, q over 10 decades: cells and in-cell positions follow pdf() (chi2)",
          "[directional_cache]") {
  // Two precision defects this catches: (1) a cell whose q is below half an ulp of the prefix
  // before it was never drawn while cell_pdf() said otherwise; (2) the in-cell position came
  // from the remainder of the number that chose the cell, which in a low-share cell has only a
  // few distinct values (here about 8 for the cells below 1e-6 of the total).
  const grid_shape g{256, 128};
  directional_cache<glm::vec3> cache(g);
  pcg32 rng(35, 7);
  for (std::uint32_t k = 0; k < g.cells(); ++k) {
    const float q = float(std::pow(10.0, -10.0 * rng.next_double()));
    cache.record<cv_order::none>(cell_centre_direction(k, g), glm::vec3(q));
  }
  REQUIRE_FALSE(cache.uses_uniform_pdf());
  const int samples = 4000000;
  std::vector<double> cells(g.cells(), 0.0), expected(g.cells());
  std::vector<double> in_cell(16 * 16, 0.0);  // (s, t) inside the low-share cells
  double in_cell_draws = 0.0;
  for (int n = 0; n < samples; ++n) {
    const auto s = cache.sample({rng.next_float(), rng.next_float(), rng.next_float()});
    cells[s.cell] += 1.0;
    if (cache.cell_pdf(s.cell) / float(g.cells()) * four_pi < 1e-6f) {
      const float fs = s.st.x * float(g.width) - float(s.cell % g.width);
      const float ft = s.st.y * float(g.height) - float(s.cell / g.width);
      const auto bs = std::min<std::size_t>(15, std::size_t(fs * 16.0f));
      const auto bt = std::min<std::size_t>(15, std::size_t(ft * 16.0f));
      in_cell[bt * 16 + bs] += 1.0;
      in_cell_draws += 1.0;
    }
  }
  for (std::uint32_t k = 0; k < g.cells(); ++k) {
    REQUIRE(cache.cell_pdf(k) > 0.0f);
    expected[k] = samples * double(cache.cell_pdf(k)) * g.cell_solid_angle();
  }
  const auto res = smc_test::chi2_test(cells, expected);
  INFO("cells: chi2 " << res.statistic << " dof " << res.dof << " pooled " << res.pooled_bins);
  CHECK(res.impossible == 0);
  CHECK(res.p_value >= smc_test::test_alpha);
  REQUIRE(in_cell_draws >= 2000.0);
  const auto pos = smc_test::chi2_test(in_cell, std::vector<double>(256, in_cell_draws / 256.0));
  INFO("in-cell positions: " << in_cell_draws << " draws, chi2 " << pos.statistic);
  CHECK(pos.p_value >= smc_test::test_alpha);
}

TEST_CASE("a wrong pdf fails the chi2 test (the test can fail)", "[directional_cache]") {
  // Sampling cache A and scoring against cache B (a slightly different q) must be detected.
  pcg32 rng(33, 3);
  const grid_shape g{8, 4};
  auto a = random_cache(g, rng);
  auto b = a;
  b.record<cv_order::none>(cell_centre_direction(5, g), glm::vec3(3.0f));
  const grid_shape bins{2 * g.width, 2 * g.height};
  std::vector<double> observed(bins.cells(), 0.0), expected(bins.cells());
  const int samples = 400000;
  for (int n = 0; n < samples; ++n)
    observed[cell_of_direction(
        a.sample({rng.next_float(), rng.next_float(), rng.next_float()}).direction, bins)] += 1.0;
  for (std::uint32_t k = 0; k < bins.cells(); ++k)
    expected[k] = samples * double(b.pdf(cell_centre_direction(k, bins))) * bins.cell_solid_angle();
  CHECK(smc_test::chi2_test(observed, expected).p_value < smc_test::test_alpha);
}

TEST_CASE("the pdf integrates to 1", "[directional_cache]") {
  pcg32 rng(34, 4);
  for (grid_shape g : {grid_shape{2, 1}, grid_shape{8, 4}, grid_shape{64, 32}}) {
    const auto cache = random_cache(g, rng);
    // aligned midpoint rule: exact for a piecewise-constant pdf
    const grid_shape q{4 * g.width, 4 * g.height};
    double integral = 0.0;
    for (std::uint32_t k = 0; k < q.cells(); ++k)
      integral += double(cache.pdf(cell_centre_direction(k, q))) * q.cell_solid_angle();
    CHECK(std::abs(integral - 1.0) <= 1e-5);
    // Monte Carlo over uniform directions, independent of the grid: E[4π p] = 1
    double sum = 0.0, sum2 = 0.0;
    const int n = 200000;
    for (int i = 0; i < n; ++i) {
      const double v = four_pi * cache.pdf(uniform_sphere(rng));
      sum += v;
      sum2 += v * v;
    }
    const double mean = sum / n, se = std::sqrt((sum2 / n - mean * mean) / n);
    CHECK(std::abs(mean - 1.0) <= smc_test::z_threshold * se);
  }
}

TEST_CASE("refine() keeps mean() and pdf(w) as functions of w", "[directional_cache]") {
  pcg32 rng(35, 5);
  auto cache = learned_cache(rng);
  const auto before = cache;
  cache.refine();
  CHECK(cache.shape() == grid_shape{2 * before.shape().width, 2 * before.shape().height});
  CHECK(glm::length(cache.mean() - before.mean()) <= 1e-6f * glm::length(before.mean()));
  CHECK(cache.mean_counter() == before.mean_counter());
  CHECK(cache.counter_sum() == 4 * before.counter_sum());
  // up to the rounding the tree adds to tiny cells (partial_sum_tree: an interval is at least
  // one ulp of the prefix before it, ≤ 2^-23 of the total), the same function of ω
  const float floor = std::ldexp(1.0f, -23) * float(cache.cells()) * inv_four_pi;
  for (int n = 0; n < 20000; ++n) {
    const glm::vec3 w = uniform_sphere(rng);
    const float a = cache.pdf(w), b = before.pdf(w);
    CHECK(std::abs(a - b) <= 1e-5f * b + floor);
  }
}

TEST_CASE("dividing the counters floors them at 1", "[directional_cache]") {
  pcg32 rng(36, 6);
  directional_cache<glm::vec3> cache({8, 4});
  for (int n = 0; n < 3000; ++n) cache.record(uniform_sphere(rng), glm::vec3(1.0f));
  cache.refine();
  cache.divide_counters(32);
  std::uint64_t sum = 0;
  for (std::uint32_t k = 0; k < cache.cells(); ++k) {
    CHECK(cache.counter(k) >= 1);
    sum += cache.counter(k);
  }
  CHECK(sum == cache.counter_sum());
  CHECK(cache.mean_counter() == Approx(double(sum) / cache.cells()));
}

TEST_CASE("record() is the running average of method.md section 4", "[directional_cache]") {
  directional_cache<glm::vec3> cache({4, 2});
  const glm::vec3 w = cell_centre_direction(5, cache.shape());
  // cv0: q learns |L|, c the mean of L (negative values averaged in like any other)
  const glm::vec3 values[] = {{1, 2, 3}, {-4, 0, 1}, {0.5f, -1, -2}};
  glm::vec3 c(0.0f);
  float q = 0.0f;
  int n = 0;
  for (const glm::vec3& L : values) {
    REQUIRE(cache.record<cv_order::none>(w, L));
    ++n;
    c += (L - c) / float(n);
    q += ((std::abs(L.x) + std::abs(L.y) + std::abs(L.z)) / 3.0f - q) / float(n);
  }
  CHECK(glm::length(cache.coefficient(5) - c) <= 1e-6f);
  CHECK(cache.coefficient(5).x < 0.0f);  // a negative mean is kept, unclamped
  CHECK(std::abs(cache.pdf_coefficient(5) - q) <= 1e-6f);
  CHECK(cache.counter(5) == 3);
  CHECK(cache.counter_sum() == 3);

  // cv1: g is the cell's c before the update
  directional_cache<glm::vec3> c1({4, 2});
  c1.record<cv_order::constant>(w, glm::vec3(2.0f));  // g = 0: r = 2
  c1.record<cv_order::constant>(w, glm::vec3(4.0f));  // g = 2: r = 2
  CHECK(c1.pdf_coefficient(5) == Approx(2.0f));
  CHECK(c1.coefficient(5).x == Approx(3.0f));

  // cv2: g is the bilinear g̃ at w before the update
  directional_cache<glm::vec3> c2({4, 2});
  c2.record<cv_order::linear>(w, glm::vec3(2.0f));
  const glm::vec3 w2 = st_to_direction({0.4f, 0.3f});
  const glm::vec3 g = c2.cached_radiance(w2);
  const std::uint32_t k2 = cell_of_direction(w2, c2.shape());
  const float q_before = c2.pdf_coefficient(k2);
  const std::uint32_t count_before = c2.counter(k2);
  c2.record<cv_order::linear>(w2, glm::vec3(1.0f));
  const float r = (std::abs(1.0f - g.x) + std::abs(1.0f - g.y) + std::abs(1.0f - g.z)) / 3.0f;
  CHECK(c2.pdf_coefficient(k2) == Approx(q_before + (r - q_before) / float(count_before + 1)));
}

TEST_CASE("non-finite radiance and directions leave the state unchanged and are counted",
          "[directional_cache]") {
  pcg32 rng(37, 7);
  auto cache = random_cache({8, 4}, rng);
  const auto before = cache;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  const glm::vec3 w = uniform_sphere(rng);
  CHECK_FALSE(cache.record(w, glm::vec3(nan, 0, 0)));
  CHECK_FALSE(cache.record(w, glm::vec3(0, inf, 0)));
  CHECK_FALSE(cache.record(w, glm::vec3(0, 0, -inf)));
  CHECK_FALSE(cache.record(glm::vec3(0.0f), glm::vec3(1.0f)));
  CHECK_FALSE(cache.record(glm::vec3(nan, 1, 0), glm::vec3(1.0f)));
  CHECK(cache.rejected_records() == 5);
  for (std::uint32_t k = 0; k < cache.cells(); ++k) {
    CHECK(cache.coefficient(k) == before.coefficient(k));
    CHECK(cache.pdf_coefficient(k) == before.pdf_coefficient(k));
    CHECK(cache.counter(k) == before.counter(k));
  }
  CHECK(cache.counter_sum() == before.counter_sum());
  CHECK(cache.mean() == before.mean());
}

TEST_CASE("huge finite radiance does not overflow", "[directional_cache]") {
  directional_cache<glm::vec3> cache({4, 2});
  pcg32 rng(38, 8);
  for (int n = 0; n < 1000; ++n) {
    const float big = (n % 2 ? 3.0e38f : -3.0e38f);
    REQUIRE(cache.record(uniform_sphere(rng), glm::vec3(big, -big, 1.0f)));
  }
  for (std::uint32_t k = 0; k < cache.cells(); ++k) {
    const glm::vec3 c = cache.coefficient(k);
    CHECK((std::isfinite(c.x) && std::isfinite(c.y) && std::isfinite(c.z)));
    CHECK(std::isfinite(cache.pdf_coefficient(k)));
  }
  CHECK(std::isfinite(cache.pdf_coefficients().total()));
  const glm::vec3 m = cache.mean();
  CHECK((std::isfinite(m.x) && std::isfinite(m.y)));
  for (int n = 0; n < 100; ++n) {
    const auto s = cache.sample({rng.next_float(), rng.next_float(), rng.next_float()});
    CHECK(s.pdf > 0.0f);
    CHECK(std::isfinite(s.pdf));
    const glm::vec3 g = cache.cached_radiance(s.direction);
    CHECK((std::isfinite(g.x) && std::isfinite(g.y) && std::isfinite(g.z)));
  }
}

TEST_CASE("uniform sampling while some q is 0", "[directional_cache]") {
  directional_cache<glm::vec3> cache({2, 1});
  CHECK(cache.uses_uniform_pdf());
  CHECK(cache.pdf({0, 0, 1}) == Approx(inv_four_pi));
  cache.record<cv_order::none>({1, 0, 0}, glm::vec3(1.0f));  // column 0 only
  CHECK(cache.uses_uniform_pdf());
  pcg32 rng(39, 9);
  int col1 = 0;
  for (int n = 0; n < 10000; ++n) {
    const auto s = cache.sample({rng.next_float(), rng.next_float(), rng.next_float()});
    CHECK(s.pdf == Approx(inv_four_pi));
    col1 += int(s.cell == 1);
  }
  CHECK(std::abs(col1 - 5000) <= 6 * 50);
  cache.record<cv_order::none>({-1, 0, 0}, glm::vec3(3.0f));  // column 1
  CHECK_FALSE(cache.uses_uniform_pdf());
  CHECK(cache.cell_pdf(1) == Approx(0.75f * 2.0f * inv_four_pi));
}

TEST_CASE("a float (mono) cache works the same way", "[directional_cache]") {
  pcg32 rng(40, 10);
  directional_cache<float> cache({4, 2});
  for (int n = 0; n < 20000; ++n) {
    const glm::vec3 w = uniform_sphere(rng);
    cache.record(w, lobe(w).x - 0.2f);  // negative values included
  }
  CHECK_FALSE(cache.uses_uniform_pdf());
  double integral = 0.0;
  const grid_shape q{16, 8};
  for (std::uint32_t k = 0; k < q.cells(); ++k)
    integral += double(cache.pdf(cell_centre_direction(k, q))) * q.cell_solid_angle();
  CHECK(std::abs(integral - 1.0) <= 1e-5);
  CHECK(cache.mean() < 0.5f);
}

TEST_CASE("learning stays correct at 10^8 records into one cell", "[directional_cache]") {
  // With the weight 1/(C + 1) in float, once C ≳ 10^6 a record within 2^-24·C of c rounds away;
  // with a skewed L only the large deviations registered and c drifted upwards without bound.
  // Beyond the learning window (2^14 records) the averages are exponential moving averages:
  // c and q then fluctuate around E[L] and E|L - g̃| with standard deviation σ/√(2·2^14).
  directional_cache<float> cache({2, 1});
  pcg32 rng(36, 8);
  const double mu = 1.0;  // L exponential with mean 1: E[L] = 1, and with g̃ = 0, E|L| = 1
  bool accepted = true;
  for (int n = 0; n < 100000000; ++n) {
    const float L = float(-mu * std::log1p(-double(rng.next_float())));
    accepted &= cache.record_in_cell(0, L, 0.0f);
  }
  CHECK(accepted);
  const double sd = mu / std::sqrt(2.0 * double(directional_cache<float>::learning_window));
  INFO("c " << cache.coefficient(0) << " q " << cache.pdf_coefficient(0) << " sd " << sd);
  CHECK(cache.counter(0) == 100000000u);
  CHECK(std::abs(double(cache.coefficient(0)) - mu) <= 6.0 * sd);
  CHECK(std::abs(double(cache.pdf_coefficient(0)) - mu) <= 6.0 * sd);
}
