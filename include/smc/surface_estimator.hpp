// A diffuse surface vertex (beyond the paper; method.md, "Surfaces"): the reflected radiance
// L_r = ρ·∫ L(ω) max(0, n·ω)/π dω at a point x of a Lambertian surface, estimated with the
// same cache the medium uses (one instance; records from surface and medium vertices).
//
//   sampling: the strategy's mixture (1 - ε)·p_product + ε·p_lobe with p_lobe = ½ cosine +
//     ½ uniform (surface_lobe), so that p > 0 on the whole sphere, where the control variate
//     lives, and p_product the cache's PDF times the Lambertian factor at the cell centres
//     (surface_view: no cache sample is spent below the surface); is0 samples p_lobe; plain
//     Monte Carlo (is0_cv0) the cosine alone.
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

#include <algorithm>
#include <cassert>
#include <cmath>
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

// A surface vertex's sampling distribution, a sample_x / x_pdf pair as vertex_view's (is1):
// (1 - ε)·p_product + ε·p_lobe, where p_product draws cell k ∝ w_k = q_k·max(0, n·ω_k) (q_k
// the leaf's PDF coefficient, 1 while it samples uniformly; ω_k the cell's centre) and ω
// uniformly inside it: density w_k/Σw · N/4π. Cells centred below the surface get no cache
// samples (their f is 0 but for a sliver the lobe's cosine half covers). One O(N) pass builds
// Σw and the control variate's G together; sampling is O(N), pdf(ω) O(1). Without a centre
// table, with Σw = 0, or for is0: p_lobe alone.
template <typename Strategy, typename Spectrum>
class surface_view {
 public:
  using sample_result = typename vertex_view<Strategy, Spectrum, surface_lobe>::sample_result;
  static constexpr cv_order order = Strategy::control_variate;
  // ε is at least this: the lobe alone covers the above-horizon slivers of cells centred below
  // it (f > 0 there, where p_product is 0), so ε = 0 would lose their light (a bias) — the
  // in-scatter product's reason too (vertex_view.hpp)
  static constexpr float min_defensive = min_product_defensive;

  surface_view(leaf_view<Spectrum> leaf, const surface_lobe& lobe, const glm::vec3& wo,
               float defensive, const glm::vec3* centres)
      : leaf_(leaf),
        lobe_(&lobe),
        wo_(safe_normalize(wo)),
        centres_(centres),
        G_(spectrum_traits<Spectrum>::zero()),
        eps_(1.0f) {
    constexpr bool cv = order != cv_order::none;
    if (!centres_ || !(cv || Strategy::importance_sampling)) return;
    // G = (4/N)·Σ_k c_k·max(0, n·ω_k) and Σw in one pass
    const std::uint32_t N = leaf_.shape().cells();
    float total = 0.0f;
    for_each_front_cell([&](std::uint32_t k, float c) {
      if constexpr (cv) G_ = G_ + scale(leaf_.coefficient(k), c);
      if constexpr (Strategy::importance_sampling) total += weight(k, c);
      return true;
    });
    G_ = scale(G_, 4.0f / float(N));
    total_ = total;
    if (Strategy::importance_sampling && total_ > 0.0f && std::isfinite(total_))
      eps_ = std::max(min_defensive, detail::clamp_defensive(defensive));
  }

  const leaf_view<Spectrum>& leaf() const { return leaf_; }
  const surface_lobe& phase_function() const { return *lobe_; }
  const glm::vec3& wo() const { return wo_; }
  float defensive() const { return eps_; }
  // G of the cell-constant control variate (0 without a centre table or for cv0).
  const Spectrum& integral() const { return G_; }
  Spectrum control_at(const glm::vec2& st) const { return leaf_.template control_at<order>(st); }
  // The Lambertian factor max(0, n·ω)/π.
  float phase(const glm::vec3& w) const { return lobe_->eval(wo_, w); }

  // u.x chooses the component and, for the product, the cell; (u.y, u.z) the point in it.
  sample_result sample(const glm::vec3& u) const {
    const glm::vec2 uv{u.y, u.z};
    if (eps_ < 1.0f && !(u.x < eps_)) {
      const std::uint32_t k = pick(detail::remap(u.x, eps_, 1.0f - eps_));
      const glm::vec2 st = sample_cell_st(k, leaf_.shape(), uv);
      const glm::vec3 w = st_to_direction(st);
      return {w, st, k, mixture(k, lobe_->pdf(wo_, w))};
    }
    const phase_sample ps = lobe_->sample(wo_, uv);
    const glm::vec2 st = direction_to_st(ps.direction);
    const std::uint32_t k = cell_of(st, leaf_.shape());
    return {ps.direction, st, k, mixture(k, ps.pdf)};
  }
  float pdf(const glm::vec3& w) const {
    return mixture(cell_of_direction(w, leaf_.shape()), lobe_->pdf(wo_, w));
  }

 private:
  // n·ω_k, the one expression the sums, the draw and the density all read.
  float centre_cosine(std::uint32_t k) const {
    const glm::vec3 n = lobe_->n, w = centres_[k];
    return n.x * w.x + n.y * w.y + n.z * w.z;
  }
  // w_k for c = n·ω_k.
  float weight(std::uint32_t k, float c) const {
    if (!(c > 0.0f)) return 0.0f;
    const float q = leaf_.uniform() ? 1.0f : float(leaf_.pdf_coefficient(k));
    return q > 0.0f ? q * c : 0.0f;
  }
  // The cell whose share of Σw holds u·Σw (the last positive one if rounding overshoots).
  std::uint32_t pick(float u) const {
    const float x = u * total_;
    float acc = 0.0f;
    std::uint32_t last = 0;
    for_each_front_cell([&](std::uint32_t k, float c) {
      const float w = weight(k, c);
      if (!(w > 0.0f)) return true;
      acc += w;
      last = k;
      return !(x < acc);
    });
    return last;
  }
  // f(k, n·ω_k) for every cell k centred above the surface, until f returns false. (Visiting
  // only each row's arc above the horizon was tried: at the 16 × 8 leaves it still visits 70 %
  // of the cells and its per-row trigonometry made view() slower.)
  template <typename F>
  void for_each_front_cell(F&& f) const {
    const std::uint32_t N = leaf_.shape().cells();
    for (std::uint32_t k = 0; k < N; ++k) {
      const float c = centre_cosine(k);
      if (c > 0.0f && !f(k, c)) return;
    }
  }
  float mixture(std::uint32_t k, float lobe_pdf) const {
    if (!(eps_ < 1.0f)) return lobe_pdf;
    const float p =
        weight(k, centre_cosine(k)) / total_ * float(leaf_.shape().cells()) * inv_four_pi;
    return (1.0f - eps_) * p + eps_ * lobe_pdf;
  }

  leaf_view<Spectrum> leaf_;
  const surface_lobe* lobe_;
  glm::vec3 wo_;
  const glm::vec3* centres_;
  Spectrum G_;
  float total_ = 0.0f;
  float eps_;  // 1: the lobe alone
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
  using view_type = surface_view<Strategy, Spectrum>;
  static constexpr bool uses_cv = Strategy::control_variate != cv_order::none;
  static constexpr float default_surface_defensive = 0.3f;

  explicit surface_estimator(const cache_type& cache, float defensive = default_surface_defensive,
                             std::uint32_t max_cv_cells = 512)
      : cache_(&cache), eps_(detail::clamp_defensive(defensive)), centres_(max_cv_cells) {}

  // The vertex at x with normal n (unit, on the side ω_o leaves from): one leaf lookup. The
  // lobe must outlive the view. view.pdf(ω) is the density begin() draws with (for MIS).
  view_type view(const glm::vec3& x, const glm::vec3& wo, const surface_lobe& lobe) const {
    const leaf_view<Spectrum> l = cache_->view(x);
    return view_type(l, lobe, wo, eps_, centres_.find(l.shape()));
  }
  view_type view(const glm::vec3&, const glm::vec3&, surface_lobe&&) const = delete;  // dangles

  // G of the vertex (0 without a control variate), computed by view() in its O(N) pass.
  Spectrum integral(const view_type& v) const { return v.integral(); }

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
