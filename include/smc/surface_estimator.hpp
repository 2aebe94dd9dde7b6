// A diffuse surface vertex (beyond the paper; docs/method.md, "Surfaces"): the reflected
// radiance L_r = ρ·∫ L(ω) max(0, n·ω)/π dω at a point x of a Lambertian surface, estimated with
// the same cache the medium uses (one instance; records from surface and medium vertices).
// It is the vertex distribution (vertex_distribution.hpp) of the lobe Φ = max(0, n·ω)/π:
//   product form (the leaf's shape tabulated, at most max_cv_cells cells): is1 samples
//     (1 - ε)·p_product + ε·p_lobe, p_product ∝ q_k·max(0, n·ω_k) (no cache sample is spent
//     below the surface), p_lobe = ½ cosine + ½ uniform (surface_lobe: p > 0 on the whole
//     sphere, where the control variate lives); the control variate is the cell-constant
//     g = c_k·max(0, n·ω_k)/π, G = (4π/N)·Σ_k c_k·max(0, n·ω_k)/π exact. (The cosine-weighted
//     integral of the B-spline itself is not closed-form, so cv2 uses this order-0 form too.)
//   lobe form (any other shape, and plain Monte Carlo, is0_cv0): p_lobe, no control variate.
// estimate: L_r/ρ = G + (f - g)/p, f = L(ω)·max(0, n·ω)/π. A sample below the surface has
// f = 0 and needs no trace (traced() false): its estimate is G - g/p. The record is (x, ω, L)
// with the strategy's g̃(ω), as at a medium vertex.
#pragma once

#include "smc/cell_centres.hpp"
#include "smc/estimator.hpp"
#include "smc/phase.hpp"
#include "smc/vertex_distribution.hpp"

#include <cstdint>

namespace smc {

// The defensive lobe of a surface vertex around the unit normal n: eval is the Lambertian
// factor max(0, n·ω)/π; sample() and pdf() are the mixture ½ cosine + ½ uniform sphere
// (u.x picks the component and is reused, rescaled, inside it).
struct surface_lobe {
  glm::vec3 n{0.0f, 0.0f, 1.0f};
  float eval(const glm::vec3& wo, const glm::vec3& wi) const { return cosine_lobe{n}.eval(wo, wi); }
  float pdf(const glm::vec3& wo, const glm::vec3& wi) const {
    return 0.5f * cosine_lobe{n}.eval(wo, wi) + 0.5f * inv_four_pi;
  }
  phase_sample sample(const glm::vec3& wo, const glm::vec2& u) const {
    const glm::vec3 wi = u.x < 0.5f ? cosine_lobe{n}.sample(wo, {2.0f * u.x, u.y}).direction
                                    : sample_uniform_sphere({2.0f * u.x - 1.0f, u.y});
    return {wi, pdf(wo, wi)};
  }
};

template <typename Strategy, typename Spectrum = glm::vec3>
class surface_estimator : public detail::recording_estimator<surface_estimator<Strategy, Spectrum>,
                                                             Strategy, Spectrum> {
 public:
  using sample = vertex_sample<Spectrum>;
  using distribution_type = vertex_distribution<Strategy, Spectrum, surface_lobe>;
  static constexpr float default_surface_defensive = 0.3f;

  explicit surface_estimator(cache_query<Spectrum> cache,
                             float defensive = default_surface_defensive,
                             std::uint32_t max_cv_cells = lobe_table::capacity)
      : cache_(cache),
        eps_(detail::clamp_defensive(defensive)),
        centres_(max_cv_cells < lobe_table::capacity ? max_cv_cells : lobe_table::capacity) {}

  // The vertex at x with normal lobe.n (unit, on the side ω_o leaves from): one leaf lookup;
  // `table` receives the lobe at the leaf's cell centres. The lobe and the table must outlive
  // the distribution; its pdf(ω) is the density begin() draws with (for MIS).
  distribution_type distribution(const glm::vec3& x, const glm::vec3& wo, const surface_lobe& lobe,
                                 lobe_table& table) const {
    const leaf_view<Spectrum> l = cache_.view(x);
    const glm::vec3 w = safe_normalize(wo);
    if constexpr (Strategy::uses_cache) table.fill(centres_, l.shape(), lobe, w);
    const bool fits = Strategy::uses_cache && table.fits(l.shape());
    return distribution_type(l, lobe, w, eps_, fits ? vertex_form::product : vertex_form::lobe,
                             fits ? &table : nullptr);
  }
  distribution_type distribution(const glm::vec3&, const glm::vec3&, const surface_lobe&&,
                                 lobe_table&) const = delete;  // dangles

  // Draws ω_i (u: vertex_distribution::sample's three numbers) with g and G, from d: its
  // pdf(ω) is the density of every strategy's draw (plain MC, is0_cv0, records nothing).
  sample begin(const glm::vec3& x, const distribution_type& d, const glm::vec3& u) const {
    return sample_vertex(x, d, u);
  }

  // G + (f - g)/p for the traced L (L is ignored when !traced()).
  Spectrum value(const sample& s, const Spectrum& L) const { return s.value(L); }

 private:
  cache_query<Spectrum> cache_;
  float eps_;
  cell_centre_table centres_;
};

}  // namespace smc
