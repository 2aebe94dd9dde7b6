// Spherical harmonics (spherical_harmonics.hpp): orthonormality, the addition theorem, the
// tabulated cell integrals, and Funk-Hecke for every zonal lobe (the identity the harmonic
// control variate's exact integral rests on).
#include "smc/phase.hpp"
#include "smc/radiance_cache.hpp"
#include "smc/random.hpp"
#include "smc/recorder.hpp"
#include "smc/spherical_harmonics.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

using namespace smc;

namespace {
constexpr double kPi = 3.14159265358979323846;

// ∫ f(ω) dω over the sphere on an n × 2n midpoint grid in (s, t) (equal-area: dω = 4π ds dt).
template <typename F>
void integrate(int n, F&& f) {
  for (int b = 0; b < 2 * n; ++b)
    for (int a = 0; a < 2 * n; ++a) {
      const glm::vec3 w =
          st_to_direction({(float(a) + 0.5f) / float(2 * n), (float(b) + 0.5f) / float(2 * n)});
      f(w, 4.0 * kPi / double(4 * n * n));
    }
}
}  // namespace

TEST_CASE("the real SH basis is orthonormal and obeys the addition theorem", "[sh]") {
  double gram[sh_terms][sh_terms] = {};
  integrate(400, [&](const glm::vec3& w, double dw) {
    float y[sh_terms];
    sh_basis(w, y);
    for (int i = 0; i < sh_terms; ++i)
      for (int j = 0; j < sh_terms; ++j) gram[i][j] += double(y[i]) * double(y[j]) * dw;
  });
  for (int i = 0; i < sh_terms; ++i)
    for (int j = 0; j < sh_terms; ++j) {
      INFO(i << ", " << j);
      CHECK(std::abs(gram[i][j] - (i == j ? 1.0 : 0.0)) <= 1e-4);
    }
  const glm::vec3 a = glm::normalize(glm::vec3(0.3f, -0.7f, 0.2f));
  const glm::vec3 b = glm::normalize(glm::vec3(-0.5f, 0.1f, 0.8f));
  float ya[sh_terms], yb[sh_terms];
  sh_basis(a, ya);
  sh_basis(b, yb);
  const double mu = double(glm::dot(a, b));
  const double p[4] = {1.0, mu, 0.5 * (3 * mu * mu - 1), 0.5 * mu * (5 * mu * mu - 3)};
  for (int l = 0; l <= sh_degree; ++l) {
    double sum = 0.0;
    for (int i = l * l; i < (l + 1) * (l + 1); ++i) sum += double(ya[i]) * double(yb[i]);
    CHECK(sum == Approx((2 * l + 1) / (4 * kPi) * p[l]).epsilon(1e-5).margin(1e-6));
  }
}

TEST_CASE("cell integrals of Y_lm match fine quadrature and sum to the sphere's", "[sh]") {
  for (const grid_shape g :
       {grid_shape{2, 1}, grid_shape{4, 2}, grid_shape{16, 8}, grid_shape{3, 5}}) {
    const sh_cell_integrals I(g);
    double total[sh_terms] = {};
    for (std::uint32_t k = 0; k < g.cells(); ++k)
      for (int l = 0; l < sh_terms; ++l) total[l] += I.cell(k)[l];
    INFO(g.width << " x " << g.height);
    CHECK(total[0] == Approx(std::sqrt(4.0 * kPi)).epsilon(1e-6));
    for (int l = 1; l < sh_terms; ++l) CHECK(std::abs(total[l]) <= 1e-5);
    // cell 0 and the last cell against a fine midpoint rule in (θ, φ) inside them (in (s, t)
    // the integrand has a square-root singularity at the poles)
    for (std::uint32_t k : {0u, g.cells() - 1}) {
      double brute[sh_terms] = {};
      const int m = 1000;
      const std::uint32_t i = k % g.width, j = k / g.width;
      const double th0 = std::acos(1.0 - 2.0 * j / g.height),
                   th1 = std::acos(1.0 - 2.0 * (j + 1) / g.height);
      const double ph0 = 2.0 * kPi * i / g.width, ph1 = 2.0 * kPi * (i + 1) / g.width;
      for (int b = 0; b < m; ++b)
        for (int a = 0; a < m; ++a) {
          const double th = th0 + (th1 - th0) * (b + 0.5) / m;
          const double ph = ph0 + (ph1 - ph0) * (a + 0.5) / m;
          double y[sh_terms];
          sh_basis(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th), y);
          for (int l = 0; l < sh_terms; ++l)
            brute[l] += y[l] * std::sin(th) * (th1 - th0) * (ph1 - ph0) / double(m * m);
        }
      for (int l = 0; l < sh_terms; ++l)
        CHECK(std::abs(I.cell(k)[l] - brute[l]) <= 1e-5 * (th1 - th0) * (ph1 - ph0));
    }
  }
  sh_cell_integral_set set;
  CHECK(set.find({8, 4}) == set.find({8, 4}));
  CHECK(set.find({8, 4})->shape() == grid_shape{8, 4});
  CHECK(set.find({128, 128}) == nullptr);  // more than max_cells
}

TEST_CASE("a leaf's harmonics follow its records, immediate and staged", "[sh]") {
  for (const bool staged : {false, true}) {
    radiance_cache_config cfg;
    cfg.threshold = 16.0;
    cfg.max_depth = 3;
    cfg.harmonics = true;
    radiance_cache<glm::vec3> cache(cfg);
    std::vector<staged_recorder<glm::vec3>> rec(1);
    pcg32 rng(3, 1);
    for (int i = 0; i < 60000; ++i) {
      const glm::vec3 x = glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 0.5f;
      const glm::vec3 w = sample_uniform_sphere({rng.next_float(), rng.next_float()});
      const glm::vec3 L(1.0f + w.x, 0.5f + w.z * w.z, 2.0f * rng.next_float());
      if (staged) {
        rec[0].begin_path(std::uint64_t(i));
        rec[0].record<cv_order::linear>(
            cache_record<glm::vec3>{x, w, L, cache.hint<cv_order::linear>(x, w)});
        if (i % 5000 == 4999) merge_stage(cache, rec);
      } else {
        cache.record<cv_order::linear>(x, w, L);
      }
    }
    if (staged) merge_stage(cache, rec);
    // a stage that records into one leaf only: the rebuild keeps the others' projections
    for (int i = 0; i < 200; ++i) {
      const glm::vec3 x(0.01f, 0.02f, 0.03f);
      const glm::vec3 w = sample_uniform_sphere({rng.next_float(), rng.next_float()});
      if (staged) {
        rec[0].begin_path(std::uint64_t(100000 + i));
        rec[0].record<cv_order::linear>(
            cache_record<glm::vec3>{x, w, glm::vec3(3.0f), cache.hint<cv_order::linear>(x, w)});
      } else {
        cache.record<cv_order::linear>(x, w, glm::vec3(3.0f));
      }
    }
    if (staged) merge_stage(cache, rec);
    INFO((staged ? "staged" : "immediate"));
    const auto& snap = cache.snapshot();
    REQUIRE(snap.harmonics());
    sh_cell_integral_set tables;
    std::size_t checked = 0;
    cache.tree().for_each_leaf([&](std::uint32_t n, const directional_cache<glm::vec3>& leaf) {
      const leaf_view<glm::vec3> v = snap.view(n);
      REQUIRE(v.harmonics() != nullptr);
      glm::vec3 fresh[sh_terms];
      tables.find(leaf.shape())->project(leaf.control_variate().data(), fresh);
      for (int i = 0; i < sh_terms; ++i)
        CHECK(glm::length(v.harmonics()[i] - fresh[i]) <= 1e-4f * (1.0f + glm::length(fresh[0])));
      // the node summary's dipole is the leaf's degree-1 part
      for (int m = 0; m < 3; ++m) CHECK(snap.dipole(n)[m] == v.harmonics()[1 + m]);
      ++checked;
    });
    CHECK(checked > 8);
  }
  // without the flag no leaf keeps any
  radiance_cache<glm::vec3> off(radiance_cache_config{});
  CHECK_FALSE(off.snapshot().harmonics());
  CHECK(off.view({0, 0, 0}).harmonics() == nullptr);
  CHECK(off.snapshot().dipole(0) == nullptr);
  off.set_harmonics(true);
  CHECK(off.view({0, 0, 0}).harmonics() != nullptr);
}

TEST_CASE("Funk-Hecke: ∫ Y_lm·Φ = a_l·Y_lm(axis) for every zonal lobe", "[sh]") {
  const glm::vec3 wo = glm::normalize(glm::vec3(0.2f, 0.5f, -0.8f));
  std::vector<float> table(33);
  for (int i = 0; i <= 32; ++i) table[std::size_t(i)] = 1.0f + float(i * i) / 100.0f;
  const tabulated_phase tab(table);
  const double_henyey_greenstein dhg(0.7f, -0.3f, 0.6f);
  const henyey_greenstein hg(0.5f);  // sharper lobes need a finer grid than this test's
  const cosine_lobe cl{glm::normalize(glm::vec3(0.1f, -0.3f, 0.9f))};
  auto check = [&](const auto& lobe, const char* name) {
    INFO(name);
    double sum[sh_terms] = {};
    integrate(600, [&](const glm::vec3& w, double dw) {
      float y[sh_terms];
      sh_basis(w, y);
      const double phi = double(lobe.eval(wo, w));
      for (int i = 0; i < sh_terms; ++i) sum[i] += double(y[i]) * phi * dw;
    });
    const zonal_moments m = lobe.moments(wo);
    float ya[sh_terms];
    sh_basis(m.axis, ya);
    for (int i = 0; i < sh_terms; ++i) {
      INFO("term " << i);
      CHECK(std::abs(sum[i] - double(m.a[sh_band(i)]) * double(ya[i])) <= 2e-4);
    }
  };
  check(hg, "HG 0.5");
  check(dhg, "double HG");
  check(tab, "tabulated");
  check(cl, "cosine lobe");
  check(isotropic_phase{}, "isotropic");
}
