// Analytic radiance fields L(ω) for the estimator tests, and their exact integrals against a
// phase function, ∫ L(ω) Φ(ω_o, ω) dω, by quadrature in double.
#pragma once

#include "smc/phase.hpp"

#include "statistics.hpp"

#include <glm/geometric.hpp>

#include <cmath>
#include <cstdint>
#include <vector>

namespace smc_test {

enum class field_kind { smooth, lobe, hemisphere };

inline const char* field_name(field_kind f) {
  return f == field_kind::smooth ? "smooth" : (f == field_kind::lobe ? "lobe" : "hemisphere");
}

// smooth: a low-order polynomial in ω; lobe: exp(k(ω·μ - 1)); hemisphere: a step across z = 0.
inline glm::vec3 field(field_kind f, const glm::vec3& w) {
  switch (f) {
    case field_kind::smooth:
      return {1.0f + 0.5f * w.x + 0.3f * w.z * w.z, 0.6f + 0.4f * w.y * w.z, 0.3f + 0.2f * w.z};
    case field_kind::lobe: {
      const glm::vec3 mu = glm::normalize(glm::vec3(0.3f, -0.5f, 0.8f));
      return glm::vec3(3.0f, 2.0f, 1.0f) * std::exp(30.0f * (glm::dot(w, mu) - 1.0f)) +
             glm::vec3(0.05f);
    }
    case field_kind::hemisphere:
    default:
      return w.z > 0.0f ? glm::vec3(1.0f, 0.8f, 0.5f) : glm::vec3(0.1f, 0.1f, 0.2f);
  }
}

// ∫ L Φ dω by the midpoint rule on an equal-area (s, t) grid of the global frame; exact for
// the hemisphere field at t = ½ (a grid line) and accurate to ~1e-6 for the others.
template <typename Phase>
glm::dvec3 exact_integral(field_kind f, const Phase& phase, const glm::vec3& wo, int ns = 1024,
                          int nt = 2048) {
  glm::dvec3 sum(0.0);
  for (int b = 0; b < nt; ++b)
    for (int a = 0; a < ns; ++a) {
      const glm::vec3 w =
          smc::st_to_direction({(float(a) + 0.5f) / float(ns), (float(b) + 0.5f) / float(nt)});
      sum += glm::dvec3(field(f, w)) * double(phase.eval(wo, w));
    }
  return sum * (4.0 * 3.14159265358979323846 / (double(ns) * double(nt)));
}

// A directional density integrated per bin of an (s, t) histogram on a 4 × 4 sub-grid of each
// bin (for χ² tests of sample() against pdf()): the expected probability of each bin.
template <typename Pdf>
std::vector<double> direction_histogram(Pdf&& pdf, smc::grid_shape bins) {
  std::vector<double> p(bins.cells(), 0.0);
  for (std::uint32_t b = 0; b < bins.cells(); ++b)
    for (int k = 0; k < 16; ++k) {
      const glm::vec2 st = smc::sample_cell_st(
          b, bins, {(float(k % 4) + 0.5f) / 4.0f, (float(k / 4) + 0.5f) / 4.0f});
      p[b] += double(pdf(smc::st_to_direction(st))) * bins.cell_solid_angle() / 16.0;
    }
  return p;
}

// Pearson's χ² of the bin counts of n sampled directions against the density integrated per
// bin (direction_histogram); total receives that integral (1 up to the quadrature's error).
template <typename Pdf>
chi2_result direction_chi2(const std::vector<double>& observed, Pdf&& pdf, smc::grid_shape bins,
                           double& total) {
  std::vector<double> expected = direction_histogram(pdf, bins);
  double n = 0.0;
  total = 0.0;
  for (double e : expected) total += e;
  for (double o : observed) n += o;
  for (auto& e : expected) e *= n / total;
  return chi2_test(observed, expected);
}

}  // namespace smc_test
