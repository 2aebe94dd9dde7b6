#include "smc/direction.hpp"
#include "smc/random.hpp"

#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <glm/geometric.hpp>

#include <cmath>
#include <limits>

using namespace smc;

namespace {
glm::vec3 uniform_sphere(pcg32& rng) {
  const float z = 1.0f - 2.0f * rng.next_float();
  const float r = std::sqrt(std::max(0.0f, 1.0f - z * z));
  const float phi = two_pi * rng.next_float();
  return {r * std::cos(phi), r * std::sin(phi), z};
}
bool finite2(glm::vec2 v) { return std::isfinite(v.x) && std::isfinite(v.y); }
}  // namespace

TEST_CASE("direction <-> (s, t) round-trips over 10^6 random directions", "[direction]") {
  pcg32 rng(7, 1);
  float worst_dir = 0.0f, worst_st = 0.0f;
  for (int n = 0; n < 1000000; ++n) {
    const glm::vec3 w = uniform_sphere(rng);
    const glm::vec2 st = direction_to_st(w);
    REQUIRE(st.x >= 0.0f);
    REQUIRE(st.x < 1.0f);
    REQUIRE(st.y >= 0.0f);
    REQUIRE(st.y <= 1.0f);
    const glm::vec3 back = st_to_direction(st);
    smc_test::keep_worst(worst_dir, glm::length(back - w));
    // the other way round, from a random (s, t)
    const glm::vec2 st2{rng.next_float(), rng.next_float()};
    const glm::vec2 st2b = direction_to_st(st_to_direction(st2));
    float ds = std::abs(st2b.x - st2.x);
    ds = std::min(ds, 1.0f - ds);  // s is periodic
    // near the poles s is ill-conditioned: weight its error by sin θ
    const float sin_theta = 2.0f * std::sqrt(st2.y * (1.0f - st2.y));
    worst_st = std::max({worst_st, ds * sin_theta, std::abs(st2b.y - st2.y)});
  }
  CHECK(worst_dir <= 2e-6f);
  CHECK(worst_st <= 2e-6f);
}

TEST_CASE("cell index agrees with the cell's (s, t) box", "[direction]") {
  pcg32 rng(11, 2);
  const grid_shape shapes[] = {{2, 1}, {4, 2}, {3, 5}, {64, 32}, {512, 256}};
  for (grid_shape g : shapes) {
    for (int n = 0; n < 100000; ++n) {
      const glm::vec3 w = uniform_sphere(rng);
      const glm::vec2 st = direction_to_st(w);
      const std::uint32_t k = cell_of(st, g);
      REQUIRE(k < g.cells());
      const std::uint32_t i = k % g.width, j = k / g.width;
      // st lies in [i/W, (i+1)/W) x [j/H, (j+1)/H] up to float rounding of the bounds
      CHECK(st.x * float(g.width) >= float(i) - 1e-3f);
      CHECK(st.x * float(g.width) <= float(i + 1) + 1e-3f);
      CHECK(st.y * float(g.height) >= float(j) - 1e-3f);
      CHECK(st.y * float(g.height) <= float(j + 1) + 1e-3f);
      // a point sampled inside cell k maps back to cell k
      const glm::vec2 u{rng.next_float(), rng.next_float()};
      const glm::vec2 inside = sample_cell_st(k, g, u);
      REQUIRE(cell_of(inside, g) == k);
    }
  }
}

TEST_CASE("poles and the phi seam", "[direction]") {
  const grid_shape g{8, 4};
  const glm::vec2 north = direction_to_st({0, 0, 1});
  const glm::vec2 south = direction_to_st({0, 0, -1});
  CHECK(north.y == 0.0f);
  CHECK(south.y == 1.0f);
  CHECK(cell_of(north, g) / g.width == 0);
  CHECK(cell_of(south, g) / g.width == g.height - 1);
  CHECK(finite2(north));
  CHECK(finite2(south));
  // just below the seam (y → 0⁻, x > 0): s → 1, the last column; exactly on it: column 0
  const glm::vec2 below = direction_to_st({1.0f, -1e-5f, 0.0f});
  CHECK(below.x < 1.0f);
  CHECK(cell_of(below, g) % g.width == g.width - 1);
  const glm::vec2 tiny = direction_to_st({1.0f, -1e-30f, 0.0f});  // φ + 2π rounds to 2π
  CHECK(tiny.x < 1.0f);
  CHECK(cell_of(tiny, g) % g.width < g.width);
  CHECK(cell_of(direction_to_st({1, 0, 0}), g) % g.width == 0);
  // s = 1 by hand wraps to column 0, never to index W
  CHECK(grid_coordinate_index(1.0f, g.width) == g.width - 1);
  CHECK(cell_of({0x1.fffffep-1f, 0.5f}, g) % g.width == g.width - 1);
  // st_to_direction at t = 0 and 1 is exactly the pole
  CHECK(st_to_direction({0.3f, 0.0f}) == glm::vec3(0, 0, 1));
  CHECK(st_to_direction({0.7f, 1.0f}).z == -1.0f);
}

TEST_CASE("no NaN for |w| = 1 +- 1e-6 and for degenerate directions", "[direction]") {
  pcg32 rng(3, 3);
  for (int n = 0; n < 100000; ++n) {
    glm::vec3 w = uniform_sphere(rng);
    w *= (n % 2 ? 1.0f + 1e-6f : 1.0f - 1e-6f);
    const glm::vec2 st = direction_to_st(w);
    REQUIRE(finite2(st));
    REQUIRE(st.x >= 0.0f);
    REQUIRE(st.x < 1.0f);
    REQUIRE(st.y >= 0.0f);
    REQUIRE(st.y <= 1.0f);
  }
  // poles scaled off unit length
  CHECK(direction_to_st({0, 0, 1.000001f}).y == 0.0f);
  CHECK(direction_to_st({0, 0, -1.000001f}).y == 1.0f);
  // documented fallback: zero or non-finite directions map to (0, 0.5)
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  CHECK(direction_to_st({0, 0, 0}) == glm::vec2(0.0f, 0.5f));
  CHECK(direction_to_st({nan, 0, 1}) == glm::vec2(0.0f, 0.5f));
  CHECK(direction_to_st({inf, 0, 0}) == glm::vec2(0.0f, 0.5f));
  CHECK(cell_of({nan, nan}, {4, 2}) == 0);
  // non-unit but valid directions are normalised
  const glm::vec2 a = direction_to_st({1e-3f, 2e-3f, -3e-3f});
  const glm::vec2 b = direction_to_st(glm::normalize(glm::vec3{1, 2, -3}));
  CHECK(std::abs(a.x - b.x) <= 1e-6f);
  CHECK(std::abs(a.y - b.y) <= 1e-6f);
}

TEST_CASE("cells have equal solid angle 4pi/(WH)", "[direction]") {
  // Monte Carlo: the fraction of uniform directions in each cell is 1/(WH) (χ²-free check
  // with a generous binomial bound at 6σ).
  const grid_shape g{8, 4};
  pcg32 rng(5, 5);
  std::vector<int> counts(g.cells(), 0);
  const int n = 320000;
  for (int i = 0; i < n; ++i) ++counts[cell_of_direction(uniform_sphere(rng), g)];
  const double p = 1.0 / g.cells(), sigma = std::sqrt(n * p * (1 - p));
  for (int c : counts) CHECK(std::abs(c - n * p) <= 6.0 * sigma);
  CHECK(std::abs(g.cell_solid_angle() * float(g.cells()) - four_pi) <= 1e-5f);
  CHECK(std::abs(sample_cell_pdf(g) * g.cell_solid_angle() - 1.0f) <= 1e-6f);
}
