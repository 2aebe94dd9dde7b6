// A diffuse surface vertex (beyond the paper; method.md, "Surfaces"): the reflected radiance
// L_r = ρ·∫ L(ω) max(0, n·ω)/π dω at a point x of a Lambertian surface, estimated with the
// same cache the medium uses (one instance; records from surface and medium vertices).
//
//   sampling: the strategy's mixture (1 - ε)·p_cache + ε·p_lobe with p_lobe = ½ cosine +
//     ½ uniform (surface_lobe), so that p > 0 on the whole sphere, where the control variate
//     lives; is0 samples p_lobe; plain Monte Carlo (is0_cv0) the cosine alone.
//   control variate (cv1, cv2): the cell-constant g(ω) = c_k·max(0, n·ω_k)/π, with c_k the
//     coefficient of ω's cell k and ω_k its centre, whose integral over the sphere is exact:
//     G = (4/N)·Σ_k c_k·max(0, n·ω_k). The cosine-weighted integral of the B-spline itself is
//     not closed-form, so cv2 uses this order-0 form at surfaces. G costs O(N) per vertex; for
//     a leaf of more than max_cv_cells cells (or a shape that is not a power of two) the
//     vertex uses no control variate (cv0), which stays unbiased.
//   estimate: L_r/ρ = G + (f - g)/p with f = L(ω)·max(0, n·ω)/π. A sample below the surface
//     has f = 0 and needs no trace (traced() is false): its estimate is G - g/p.
// As estimator.hpp: begin() reads one leaf state (unbiased whatever the cache learns later),
// finish() = record() + value(); the record is (x, ω, L) with the strategy's g̃(ω), as at a
// medium vertex, so both kinds of record learn the same cells the same way.
#pragma once

#include "smc/cell_centres.hpp"
#include "smc/estimator.hpp"
#include "smc/phase.hpp"
#include "smc/vertex_view.hpp"

#include <cassert>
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

// The snapshot begin() takes for one surface estimate.
template <typename Spectrum>
struct surface_sample {
  glm::vec3 position;
  glm::vec3 wo;
  glm::vec3 wi;         // the direction to trace
  float pdf;            // p(ω_i) > 0
  float cosine;         // max(0, n·ω_i)/π: f = L·cosine
  Spectrum G;           // ∫ g over the sphere (0 without a control variate)
  Spectrum g;           // g(ω_i) = c_k·max(0, n·ω_k)/π
  Spectrum g_radiance;  // the strategy's g̃(ω_i), for the record
  std::uint32_t leaf;
  grid_shape shape;
  std::uint32_t cell;
  const glm::vec3& direction() const { return wi; }
  bool traced() const { return cosine > 0.0f; }  // below the surface f = 0: nothing to trace
  // value() is affine in L: offset() + weight()·L.
  Spectrum offset() const { return G - scale(g, 1.0f / pdf); }
  float weight() const { return cosine / pdf; }
};

template <typename Strategy, typename Spectrum = glm::vec3>
class surface_estimator : public detail::recording_estimator<surface_estimator<Strategy, Spectrum>,
                                                             Strategy, Spectrum> {
 public:
  using cache_type = radiance_cache<Spectrum>;
  using sample = surface_sample<Spectrum>;
  using view_type = vertex_view<Strategy, Spectrum, surface_lobe>;
  static constexpr bool uses_cv = Strategy::control_variate != cv_order::none;
  static constexpr float default_surface_defensive = 0.3f;

  explicit surface_estimator(const cache_type& cache, float defensive = default_surface_defensive,
                             std::uint32_t max_cv_cells = 512)
      : cache_(&cache), eps_(detail::clamp_defensive(defensive)), centres_(max_cv_cells) {}

  // The vertex at x with normal n (unit, on the side ω_o leaves from): one leaf lookup. The
  // lobe must outlive the view. view.pdf(ω) is the density begin() draws with (for MIS).
  view_type view(const glm::vec3& x, const glm::vec3& wo, const surface_lobe& lobe) const {
    return view_type(cache_->view(x), lobe, wo, eps_);
  }
  view_type view(const glm::vec3&, const glm::vec3&, surface_lobe&&) const = delete;  // dangles

  // G of the vertex (0 without a control variate): O(N) in the leaf's cells.
  Spectrum integral(const view_type& v) const {
    Spectrum G = spectrum_traits<Spectrum>::zero();
    if constexpr (uses_cv) {
      const leaf_view<Spectrum>& l = v.leaf();
      const glm::vec3* c = centres_.find(l.shape());
      if (!c) return G;
      const glm::vec3& n = v.phase_function().n;
      const std::uint32_t N = l.shape().cells();
      for (std::uint32_t k = 0; k < N; ++k) {
        const float cos_k = glm::dot(n, c[k]);
        if (cos_k > 0.0f) G = G + scale(l.coefficient(k), cos_k);
      }
      G = scale(G, 4.0f / float(N));
    } else {
      (void)v;
    }
    return G;
  }

  // Draws ω_i (u: vertex_view::sample's three numbers) and reads g there; G from integral(v).
  sample begin(const glm::vec3& x, const view_type& v, const Spectrum& G,
               const glm::vec3& u) const {
    const Spectrum zero = spectrum_traits<Spectrum>::zero();
    if constexpr (!Strategy::uses_cache) {  // plain Monte Carlo: cosine sampling
      const cosine_lobe lobe{v.phase_function().n};
      const phase_sample ps = lobe.sample(v.wo(), {u.y, u.z});
      return {x, v.wo(), ps.direction, ps.pdf, ps.pdf, zero, zero, zero, 0, {}, 0};
    } else {
      const auto d = v.sample(u);
      Spectrum g = zero;
      if constexpr (uses_cv) {
        const leaf_view<Spectrum>& l = v.leaf();
        if (const glm::vec3* c = centres_.find(l.shape())) {
          const float cos_k = glm::dot(v.phase_function().n, c[d.cell]);
          if (cos_k > 0.0f) g = scale(l.coefficient(d.cell), cos_k * inv_pi);
        }
      }
      return {x,     v.wo(), d.direction,        d.pdf,           v.phase(d.direction),
              G,     g,      v.control_at(d.st), v.leaf().node(), v.leaf().shape(),
              d.cell};
    }
  }

  // G + (f - g)/p for the traced L (L is ignored when !traced()).
  Spectrum value(const sample& s, const Spectrum& L) const {
    if (!is_finite(L)) return s.G;
    return finite_or(Spectrum(s.G + scale(L, s.cosine / s.pdf) - scale(s.g, 1.0f / s.pdf)), s.G);
  }

 private:
  const cache_type* cache_;
  float eps_;
  cell_centre_table centres_;
};

}  // namespace smc
