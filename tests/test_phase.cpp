#include "smc/phase.hpp"
#include "smc/random.hpp"

#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

using namespace smc;

namespace {
// CDF of μ = ω_o·ω_i under HG: P(μ' ≤ μ) = (1 - g²)/(2g) · (1/(1-g) - 1/sqrt(1 + g² + 2gμ)),
// oriented so that μ = -1 is forward scattering.
double hg_cdf(double mu, double g) {
  if (std::abs(g) < 1e-6) return 0.5 * (mu + 1.0);
  return (1.0 - g * g) / (2.0 * g) *
         (1.0 / (1.0 - g) - 1.0 / std::sqrt(1.0 + g * g + 2.0 * g * mu));
}
const glm::vec3 directions[] = {
    glm::normalize(glm::vec3(0.3f, -0.5f, 0.8f)), {0, 0, 1}, {0, 0, -1}, {1, 0, 0}};
}  // namespace

TEST_CASE("phase functions are normalised", "[phase]") {
  for (float g : {-0.9f, -0.3f, 0.0f, 0.3f, 0.9f, 0.99f}) {
    const henyey_greenstein hg(g);
    // ∫ Φ dω = 2π ∫ Φ(μ) dμ, Simpson on a fine grid in μ
    const int n = 200000;
    double sum = 0.0;
    for (int i = 0; i <= n; ++i) {
      const double mu = -1.0 + 2.0 * i / n;
      const double w = (i == 0 || i == n) ? 1.0 : (i % 2 ? 4.0 : 2.0);
      sum += w * hg.eval_cos(float(mu));
    }
    const double integral = two_pi * sum * (2.0 / n) / 3.0;
    INFO("g = " << g);
    CHECK(std::abs(integral - 1.0) <= 1e-4);
  }
  const isotropic_phase iso;
  CHECK(iso.eval({0, 0, 1}, {1, 0, 0}) * four_pi == Approx(1.0f));
}

TEST_CASE("HG: mean cosine is g and g > 0 scatters forward", "[phase]") {
  pcg32 rng(2, 2);
  for (float g : {-0.7f, -0.3f, 0.0f, 0.3f, 0.7f}) {
    const henyey_greenstein hg(g);
    for (const glm::vec3& wo : directions) {
      const int n = 200000;
      double sum = 0.0, sum2 = 0.0;
      for (int i = 0; i < n; ++i) {
        const phase_sample s = hg.sample(wo, {rng.next_float(), rng.next_float()});
        const double c = -double(glm::dot(wo, s.direction));  // cosine to the travel direction
        sum += c;
        sum2 += c * c;
      }
      const double mean = sum / n, se = std::sqrt((sum2 / n - mean * mean) / n);
      INFO("g = " << g);
      CHECK(std::abs(mean - g) <= smc_test::z_threshold * se);
      if (g > 0.0f) CHECK(mean > 0.0);
    }
  }
}

TEST_CASE("phase samples: pdf == eval, unit directions, no NaN at |g| -> 1", "[phase]") {
  pcg32 rng(3, 3);
  for (float g : {-1.0f, -0.99999f, -0.5f, 0.0f, 0.5f, 0.99999f, 1.0f, 2.0f}) {
    const henyey_greenstein hg(g);
    CHECK(std::abs(hg.g()) <= henyey_greenstein::max_g);
    for (const glm::vec3& wo : directions) {
      for (int i = 0; i < 2000; ++i) {
        glm::vec2 u{rng.next_float(), rng.next_float()};
        if (i == 0) u = {0.0f, 0.0f};
        if (i == 1) u = {one_minus_epsilon, one_minus_epsilon};
        const phase_sample s = hg.sample(wo, u);
        REQUIRE(std::isfinite(s.pdf));
        REQUIRE(s.pdf > 0.0f);
        REQUIRE(std::abs(glm::length(s.direction) - 1.0f) <= 1e-5f);
        const float e = hg.eval(wo, s.direction);
        REQUIRE(std::isfinite(e));
        // the returned pdf is Φ at the returned direction
        CHECK(e == s.pdf);
        CHECK(hg.pdf(wo, s.direction) == e);
      }
    }
  }
  const isotropic_phase iso;
  const phase_sample s = iso.sample({0, 0, 1}, {0.3f, 0.6f});
  CHECK(s.pdf == iso.eval({0, 0, 1}, s.direction));
}

TEST_CASE("HG sample() follows Phi (chi2 over cos theta x azimuth)", "[phase]") {
  pcg32 rng(4, 4);
  const int n_mu = 20, n_phi = 8, samples = 400000;
  for (float g : {-0.6f, 0.0f, 0.3f, 0.85f}) {
    const henyey_greenstein hg(g);
    const glm::vec3 wo = directions[0];
    glm::vec3 x, y;
    orthonormal_basis(wo, x, y);
    std::vector<double> observed(n_mu * n_phi, 0.0), expected(n_mu * n_phi);
    for (int i = 0; i < samples; ++i) {
      const phase_sample s = hg.sample(wo, {rng.next_float(), rng.next_float()});
      const float mu = glm::dot(wo, s.direction);
      float phi = std::atan2(glm::dot(y, s.direction), glm::dot(x, s.direction));
      if (phi < 0.0f) phi += two_pi;
      const int a = std::min(n_mu - 1, int((mu + 1.0f) * 0.5f * n_mu));
      const int b = std::min(n_phi - 1, int(phi / two_pi * n_phi));
      observed[std::size_t(a * n_phi + b)] += 1.0;
    }
    for (int a = 0; a < n_mu; ++a)
      for (int b = 0; b < n_phi; ++b) {
        const double lo = -1.0 + 2.0 * a / n_mu, hi = -1.0 + 2.0 * (a + 1) / n_mu;
        expected[std::size_t(a * n_phi + b)] = samples * (hg_cdf(hi, g) - hg_cdf(lo, g)) / n_phi;
      }
    const auto res = smc_test::chi2_test(observed, expected);
    INFO("g = " << g << " chi2 " << res.statistic << " dof " << res.dof);
    CHECK(res.p_value >= smc_test::test_alpha);
  }
}

TEST_CASE("HG with |g| < 1e-3 is the isotropic phase, in sampling and density", "[phase]") {
  for (float g : {5e-4f, -9e-4f, 0.0f}) {
    const henyey_greenstein hg(g);
    CHECK(hg.g() == 0.0f);
    const glm::vec3 wo(0.0f, 0.0f, 1.0f);
    const phase_sample s = hg.sample(wo, {0.3f, 0.7f});
    CHECK(s.pdf == inv_four_pi);
    CHECK(hg.eval(wo, s.direction) == inv_four_pi);
  }
  CHECK(henyey_greenstein(2e-3f).g() == 2e-3f);
}

namespace {
// A tabulated phase from a Henyey-Greenstein-like forward lobe plus a back lobe, 64 pieces.
tabulated_phase cloud_like_table() {
  std::vector<float> v(65);
  for (int i = 0; i <= 64; ++i) {
    const float mu = -1.0f + 2.0f * float(i) / 64.0f;
    v[std::size_t(i)] = henyey_greenstein(0.8f).eval_cos(-mu) + 0.3f * (1.0f + mu * mu);
  }
  return tabulated_phase(v);
}

// χ² of sample() against eval() over μ (cosine to the travel direction) × azimuth, the
// expected mass of each μ bin by Simpson's rule on eval.
template <typename Phase>
smc_test::chi2_result chi2_phase(const Phase& ph, const glm::vec3& wo, pcg32& rng) {
  const int n_mu = 40, n_phi = 8, samples = 400000;
  glm::vec3 x, y;
  orthonormal_basis(-wo, x, y);
  std::vector<double> observed(n_mu * n_phi, 0.0), expected(n_mu * n_phi);
  for (int i = 0; i < samples; ++i) {
    const phase_sample s = ph.sample(wo, {rng.next_float(), rng.next_float()});
    const float mu = -glm::dot(wo, s.direction);
    float phi = std::atan2(glm::dot(y, s.direction), glm::dot(x, s.direction));
    if (phi < 0.0f) phi += two_pi;
    const int a = std::min(n_mu - 1, std::max(0, int((mu + 1.0f) * 0.5f * n_mu)));
    const int b = std::min(n_phi - 1, int(phi / two_pi * n_phi));
    observed[std::size_t(a * n_phi + b)] += 1.0;
  }
  for (int a = 0; a < n_mu; ++a) {
    const int m = 200;
    double mass = 0.0;
    for (int k = 0; k <= m; ++k) {
      const double mu = -1.0 + 2.0 * (a + double(k) / m) / n_mu;
      const double w = (k == 0 || k == m) ? 1.0 : (k % 2 ? 4.0 : 2.0);
      const glm::vec3 wi = direction_around(-wo, float(mu), 0.0f);
      mass += w * double(ph.eval(wo, wi));
    }
    mass *= two_pi * (2.0 / n_mu / m) / 3.0;
    for (int b = 0; b < n_phi; ++b) expected[std::size_t(a * n_phi + b)] = samples * mass / n_phi;
  }
  return smc_test::chi2_test(observed, expected);
}

// 2∫_0^1 μ·P_l(μ) dμ, the cosine lobe's moments, by Simpson.
double legendre_moment_cos(int l) {
  const int n = 20000;
  double sum = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double mu = double(i) / n;
    const double P[4] = {1.0, mu, 0.5 * (3 * mu * mu - 1), 0.5 * mu * (5 * mu * mu - 3)};
    const double w = (i == 0 || i == n) ? 1.0 : (i % 2 ? 4.0 : 2.0);
    sum += w * mu * P[l];
  }
  return 2.0 * sum / n / 3.0;
}

// 2π ∫ φ(μ)·P_l(μ) dμ by Simpson on eval (the reference for moments()).
template <typename Phase>
double legendre_moment(const Phase& ph, const glm::vec3& wo, int l) {
  const int n = 20000;
  double sum = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double mu = -1.0 + 2.0 * i / n;
    const double P[4] = {1.0, mu, 0.5 * (3 * mu * mu - 1), 0.5 * mu * (5 * mu * mu - 3)};
    const double w = (i == 0 || i == n) ? 1.0 : (i % 2 ? 4.0 : 2.0);
    sum += w * double(ph.eval(wo, direction_around(-wo, float(mu), 0.3f))) * P[l];
  }
  return two_pi * sum * (2.0 / n) / 3.0;
}
}  // namespace

TEST_CASE("double HG and tabulated phases: normalised, moments, pdf == eval, chi2", "[phase]") {
  pcg32 rng(6, 6);
  const double_henyey_greenstein dhg(0.85f, -0.4f, 0.75f);
  const tabulated_phase tab = cloud_like_table();
  const henyey_greenstein hg(0.9f);
  const glm::vec3 wo = directions[0];
  auto check = [&](const auto& ph, const char* name) {
    INFO(name);
    const zonal_moments m = ph.moments(wo);
    CHECK(glm::length(m.axis + wo) <= 1e-6f);
    for (int l = 0; l < 4; ++l) {
      INFO("l = " << l);
      CHECK(std::abs(double(m.a[l]) - legendre_moment(ph, wo, l)) <= 2e-4);
    }
    for (int i = 0; i < 2000; ++i) {
      const phase_sample s = ph.sample(wo, {rng.next_float(), rng.next_float()});
      REQUIRE(std::abs(glm::length(s.direction) - 1.0f) <= 1e-5f);
      CHECK(s.pdf == ph.eval(wo, s.direction));
      CHECK(s.pdf == ph.pdf(wo, s.direction));
    }
    const auto res = chi2_phase(ph, wo, rng);
    INFO("chi2 " << res.statistic << " dof " << res.dof);
    CHECK(res.p_value >= smc_test::test_alpha);
  };
  check(hg, "HG 0.9");
  check(dhg, "double HG");
  check(tab, "tabulated");
  CHECK(dhg.moments(wo).a[1] == Approx(0.75f * 0.85f - 0.25f * 0.4f));
  // a lobe with a zero piece is sampled only where it is positive, also at the ends of u
  const tabulated_phase half({0.0f, 0.0f, 1.0f, 2.0f});
  for (int i = 0; i < 1000; ++i) {
    glm::vec2 u{rng.next_float(), rng.next_float()};
    if (i < 4) u = {i % 2 ? one_minus_epsilon : 0.0f, i / 2 ? one_minus_epsilon : 0.0f};
    const phase_sample s = half.sample(wo, u);
    CHECK(s.pdf > 0.0f);
    CHECK(s.pdf == half.eval(wo, s.direction));
  }
  check(half, "tabulated with a zero piece");
  check(tabulated_phase({1.0f, 3.0f}), "tabulated, two values");
  CHECK_THROWS_AS(tabulated_phase({1.0f}), std::invalid_argument);
  CHECK_THROWS_AS(tabulated_phase({1.0f, -1.0f}), std::invalid_argument);
  CHECK_THROWS_AS(tabulated_phase({0.0f, 0.0f}), std::invalid_argument);
  CHECK_THROWS_AS(tabulated_phase({1.0f, std::nanf("")}), std::invalid_argument);
  // the cosine lobe's moments
  const cosine_lobe cl{glm::vec3(0, 0, 1)};
  for (int l = 0; l < 4; ++l) CHECK(std::abs(cl.moments(wo).a[l] - legendre_moment_cos(l)) <= 1e-4);
}
