#include "smc/bspline_grid.hpp"
#include "smc/random.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

using namespace smc;

namespace {
template <typename S>
S random_spectrum(pcg32& rng);
template <>
float random_spectrum<float>(pcg32& rng) {
  return 3.0f * rng.next_float() - 1.0f;
}
template <>
glm::vec3 random_spectrum<glm::vec3>(pcg32& rng) {
  return {3.0f * rng.next_float() - 1.0f, 3.0f * rng.next_float() - 1.0f, rng.next_float()};
}
float max_abs_diff(float a, float b) { return std::abs(a - b); }
float max_abs_diff(glm::vec3 a, glm::vec3 b) {
  const glm::vec3 d = glm::abs(a - b);
  return std::max({d.x, d.y, d.z});
}
double channel0(float v) { return v; }
double channel0(glm::vec3 v) { return v.x; }

template <typename S>
bspline_grid<S> random_grid(grid_shape g, pcg32& rng) {
  bspline_grid<S> grid(g);
  for (std::uint32_t k = 0; k < g.cells(); ++k) grid.set(k, random_spectrum<S>(rng));
  return grid;
}

// ∫ g̃ ds dt by the midpoint rule on sub-rectangles aligned with every knot (s: (i+½)/W,
// t: 0, (j+½)/H, 1): exact for the piecewise-bilinear g̃ up to rounding, and for order 0.
template <cv_order O, typename S>
double quadrature_mean(const bspline_grid<S>& grid, int sub) {
  const grid_shape g = grid.shape();
  const int ns = int(2 * g.width) * sub, nt = int(2 * g.height) * sub;
  double sum = 0.0;
  for (int b = 0; b < nt; ++b)
    for (int a = 0; a < ns; ++a) {
      const glm::vec2 st{(float(a) + 0.5f) / float(ns), (float(b) + 0.5f) / float(nt)};
      sum += channel0(grid.template evaluate<O>(st));
    }
  return sum / (double(ns) * double(nt));
}
}  // namespace

TEMPLATE_TEST_CASE("mean() equals a fine quadrature of g over the sphere", "[bspline_grid]", float,
                   glm::vec3) {
  pcg32 rng(21, 1);
  const grid_shape shapes[] = {{2, 1}, {1, 1},  {2, 2},   {4, 2},  {3, 7},
                               {8, 4}, {16, 8}, {32, 16}, {64, 32}};
  for (grid_shape g : shapes) {
    const auto grid = random_grid<TestType>(g, rng);
    double scale = 0.0;
    for (std::uint32_t k = 0; k < g.cells(); ++k) scale += std::abs(channel0(grid.coefficient(k)));
    scale /= g.cells();
    const double mean = channel0(grid.mean());
    const int sub = g.cells() >= 512 ? 2 : 4;
    INFO(g.width << "x" << g.height);
    CHECK(std::abs(quadrature_mean<cv_order::linear>(grid, sub) - mean) <= 1e-5 * scale);
    CHECK(std::abs(quadrature_mean<cv_order::constant>(grid, sub) - mean) <= 1e-5 * scale);
  }
}

TEMPLATE_TEST_CASE("g is continuous across the seam and at the poles", "[bspline_grid]", float,
                   glm::vec3) {
  pcg32 rng(22, 2);
  for (grid_shape g : {grid_shape{2, 1}, grid_shape{8, 4}, grid_shape{64, 32}}) {
    const auto grid = random_grid<TestType>(g, rng);
    for (int n = 0; n < 200; ++n) {
      const float t = rng.next_float();
      // across the seam: s = 1⁻ and s = 0
      const auto left = grid.evaluate_linear({0x1.fffffep-1f, t});
      const auto right = grid.evaluate_linear({0.0f, t});
      CHECK(max_abs_diff(left, right) <= 1e-4f);
      // at a pole every s gives the polar value
      const float s = rng.next_float();
      CHECK(max_abs_diff(grid.evaluate_linear({s, 0.0f}), grid.polar_value(0)) <= 1e-5f);
      CHECK(max_abs_diff(grid.evaluate_linear({s, 1.0f}), grid.polar_value(1)) <= 1e-5f);
      // and the limit towards the pole is the polar value
      CHECK(max_abs_diff(grid.evaluate_linear({s, 1e-6f}), grid.polar_value(0)) <= 1e-3f);
      CHECK(max_abs_diff(grid.evaluate_linear({s, 1.0f - 1e-6f}), grid.polar_value(1)) <= 1e-3f);
    }
    // continuity everywhere: a small step moves g by at most (Lipschitz bound) · step
    const float h = 1e-4f;
    float lipschitz = 0.0f;
    for (std::uint32_t k = 0; k < g.cells(); ++k)
      lipschitz = std::max(lipschitz, max_abs_diff(grid.coefficient(k), TestType(0.0f)));
    lipschitz *= 4.0f * float(std::max(g.width, g.height));
    for (int n = 0; n < 2000; ++n) {
      const glm::vec2 st{rng.next_float(), rng.next_float() * (1.0f - h)};
      CHECK(max_abs_diff(grid.evaluate_linear(st), grid.evaluate_linear(st + glm::vec2(h, h))) <=
            2.0f * lipschitz * h + 1e-5f);
    }
  }
}

TEST_CASE("g interpolates the coefficients at the cell centres", "[bspline_grid]") {
  pcg32 rng(23, 3);
  const grid_shape g{8, 4};
  const auto grid = random_grid<glm::vec3>(g, rng);
  for (std::uint32_t j = 0; j < g.height; ++j)
    for (std::uint32_t i = 0; i < g.width; ++i) {
      const glm::vec2 centre{(float(i) + 0.5f) / float(g.width),
                             (float(j) + 0.5f) / float(g.height)};
      const glm::vec3 c = grid.coefficient(j * g.width + i);
      CHECK(max_abs_diff(grid.evaluate_linear(centre), c) <= 1e-5f);
      CHECK(grid.evaluate<cv_order::constant>(centre) == c);
      CHECK(grid.evaluate<cv_order::none>(centre) == glm::vec3(0.0f));
    }
}

TEST_CASE("refine() copies each coefficient into four sub-cells and keeps the mean",
          "[bspline_grid]") {
  pcg32 rng(24, 4);
  auto grid = random_grid<glm::vec3>({4, 2}, rng);
  const glm::vec3 before = grid.mean();
  const auto coarse = grid;
  grid.refine();
  CHECK(grid.shape() == grid_shape{8, 4});
  CHECK(max_abs_diff(grid.mean(), before) <= 1e-6f);
  for (int n = 0; n < 1000; ++n) {
    const glm::vec2 st{rng.next_float(), rng.next_float()};
    CHECK(grid.evaluate<cv_order::constant>(st) == coarse.evaluate<cv_order::constant>(st));
  }
}

TEST_CASE("maintained mean does not drift over 10^7 random writes", "[bspline_grid]") {
  pcg32 rng(25, 5);
  const grid_shape g{32, 16};
  bspline_grid<glm::vec3> grid(g);
  for (int n = 0; n < 10000000; ++n) {
    const std::uint32_t k = rng.next_uint() % g.cells();
    // mixed magnitudes and signs, the hard case for a running sum
    const float mag = (n % 1000 == 0) ? 1e6f : 1.0f;
    grid.set(
        k, glm::vec3(mag * (2.0f * rng.next_float() - 1.0f), rng.next_float(), -rng.next_float()));
  }
  const glm::vec3 maintained = grid.mean();
  const glm::vec3 p0 = grid.polar_value(0), p1 = grid.polar_value(1);
  auto fresh = grid;
  fresh.rebuild_sums();
  // relative to the coefficient scale (≤ 1e6): the double sums keep ~1e-16 per write
  CHECK(max_abs_diff(maintained, fresh.mean()) <= 1e-9f * 1e6f);
  CHECK(max_abs_diff(p0, fresh.polar_value(0)) <= 1e-9f * 1e6f);
  CHECK(max_abs_diff(p1, fresh.polar_value(1)) <= 1e-9f * 1e6f);
  // and the fresh mean is the plain average
  double sum = 0.0;
  for (std::uint32_t k = 0; k < g.cells(); ++k) sum += grid.coefficient(k).y;
  CHECK(std::abs(double(fresh.mean().y) - sum / g.cells()) <= 1e-6);
}
