// One scattering vertex as a strategy sees it (§4.5, Fig. 2): the leaf at x located once, the
// phase function at ω_o, and the strategy's sampling distribution of the trace direction:
//   is1: the defensive mixture p = (1 - ε)·p_cache + ε·p_phase (method.md, "Estimators");
//        given Φ(ω_o, ω_k) at the leaf's cell centres (a phase_table, phase-aware), p_cache
//        becomes the product p_k ∝ q_k·Φ(ω_o, ω_k), constant over cell k (method.md,
//        "Anisotropy");
//   is0: p = p_phase;
// with the control variate g̃ of the strategy's order and G = ∫ g̃/4π (0 for cv0).
// sample(u) and pdf(ω) are a sample_x / x_pdf pair: pdf(ω) is the density sample() draws ω
// with, for any ω, so a renderer can weight next-event samples against cache sampling (MIS),
// and any number of directions can be drawn from one lookup (splitting). The estimators
// (estimator.hpp, ray_estimator.hpp) are built on this view.
#pragma once

#include "smc/cell_centres.hpp"
#include "smc/phase.hpp"
#include "smc/snapshot.hpp"
#include "smc/strategy.hpp"

#include <cstdint>
#include <limits>

namespace smc {

namespace detail {
// u ∈ [lo, lo + width) mapped onto [0, 1).
inline float remap(float u, float lo, float width) {
  const float v = (u - lo) / width;
  return v < one_minus_epsilon ? (v > 0.0f ? v : 0.0f) : one_minus_epsilon;
}
// ε clamped into [0, 1] (NaN → 0).
inline float clamp_defensive(float e) { return e > 0.0f ? (e < 1.0f ? e : 1.0f) : 0.0f; }
}  // namespace detail

// The defensive mixture weight ε of is1 when none is given: bounds every importance weight
// Φ/p by 1/ε (method.md, "Estimators": measured better at equal time than 0 on the test-bed).
inline constexpr float default_defensive = 0.1f;
// The least ε of a product sampler (vertex_view with a phase_table; surface_view): the
// phase function or lobe alone covers the parts of cells whose centre has a zero factor.
inline constexpr float min_product_defensive = 1e-3f;

template <typename Strategy, typename Spectrum, typename Phase>
class vertex_view {
 public:
  static constexpr cv_order order = Strategy::control_variate;

  // A trace direction and everything known about it at the vertex.
  struct sample_result {
    glm::vec3 direction;  // ω_i, unit
    glm::vec2 st;         // its (s, t) in the leaf's grid
    std::uint32_t cell;   // its cell
    float pdf;            // the strategy's density at ω_i, > 0
  };

  vertex_view(leaf_view<Spectrum> leaf, const Phase& phase, const glm::vec3& wo, float defensive)
      : leaf_(leaf),
        phase_(&phase),
        wo_(safe_normalize(wo)),
        eps_(Strategy::importance_sampling ? detail::clamp_defensive(defensive) : 1.0f) {}
  vertex_view(leaf_view<Spectrum>, const Phase&&, const glm::vec3&, float) = delete;  // dangles
  // is1 with the product p_k ∝ q_k·Φ_k, Φ_k = product->value[k] (Φ at the cell centres, for
  // this ω_o; cell_centres.hpp): O(N) here and per sample. A table of another shape, an is0
  // strategy or a zero product leave the cache's own p_k. The table must outlive the view,
  // and the view is valid until the cache next changes (immediate learning: a record into
  // its leaf moves the q_k its normaliser Σ q_k·Φ_k was summed from).
  vertex_view(leaf_view<Spectrum> leaf, const Phase& phase, const glm::vec3& wo, float defensive,
              const phase_table* product)
      : vertex_view(leaf, phase, wo, defensive) {
    if (!Strategy::importance_sampling || !product || product->shape != leaf_.shape()) return;
    // ε ≥ min_product_defensive: a cell whose centre has Φ = 0 (a phase function with zeros)
    // gets no product samples, and Φ may be > 0 elsewhere in it
    eps_ = eps_ > min_product_defensive ? eps_ : min_product_defensive;
    product_ = product;
    double total = 0.0;
    for (std::uint32_t k = 0; k < leaf_.shape().cells(); ++k) total += product_weight(k);
    product_total_ = total;
    if (!(total > 0.0) || !(total < std::numeric_limits<double>::infinity())) product_ = nullptr;
  }
  vertex_view(leaf_view<Spectrum>, const Phase&&, const glm::vec3&, float,
              const phase_table*) = delete;  // dangles

  const leaf_view<Spectrum>& leaf() const { return leaf_; }
  const Phase& phase_function() const { return *phase_; }
  const glm::vec3& wo() const { return wo_; }
  float defensive() const { return eps_; }
  // true: the cache component is the product with Φ (the constructor with a phase_table)
  bool product() const { return product_ != nullptr; }

  // G (0 for cv0) and g̃ at a direction or (s, t) (0 for cv0); the control variate of the
  // in-scatter integral is g = g̃/4π, whose integral is G.
  Spectrum mean() const {
    return order == cv_order::none ? spectrum_traits<Spectrum>::zero() : leaf_.mean();
  }
  Spectrum control_at(const glm::vec2& st) const { return leaf_.template control_at<order>(st); }
  Spectrum control(const glm::vec3& w) const { return leaf_.template control<order>(w); }

  // Φ(ω_o, ω).
  float phase(const glm::vec3& w) const { return phase_->eval(wo_, w); }

  // Draws ω_i from u ∈ [0, 1)³: u.x chooses the mixture component and, for the cache, the
  // cell; (u.y, u.z) the point inside the cell or the phase function's two numbers.
  sample_result sample(const glm::vec3& u) const {
    const glm::vec2 uv{u.y, u.z};
    if (Strategy::importance_sampling && !(u.x < eps_)) {  // the cache component
      const float ux = eps_ > 0.0f ? detail::remap(u.x, eps_, 1.0f - eps_) : u.x;
      if (product_) {
        const std::uint32_t k = product_cell(ux);
        const glm::vec2 st = sample_cell_st(k, leaf_.shape(), uv);
        const glm::vec3 w = st_to_direction(st);
        return {w, st, k, mixture(k, phase_->pdf(wo_, w))};
      }
      const auto s = leaf_.sample({ux, u.y, u.z});
      const float p =
          eps_ > 0.0f ? (1.0f - eps_) * s.pdf + eps_ * phase_->pdf(wo_, s.direction) : s.pdf;
      return {s.direction, s.st, s.cell, p};
    }
    const phase_sample ps = phase_->sample(wo_, uv);
    const glm::vec2 st = direction_to_st(ps.direction);
    const std::uint32_t cell = cell_of(st, leaf_.shape());
    return {ps.direction, st, cell, mixture(cell, ps.pdf)};
  }

  // The density sample() draws ω with.
  float pdf(const glm::vec3& w) const {
    return mixture(cell_of_direction(w, leaf_.shape()), phase_->pdf(wo_, w));
  }

 private:
  float mixture(std::uint32_t cell, float phase_pdf) const {
    if (!Strategy::importance_sampling || !(eps_ < 1.0f)) return phase_pdf;
    const float cache_pdf = product_ ? product_cell_pdf(cell) : leaf_.cell_pdf(cell);
    return (1.0f - eps_) * cache_pdf + eps_ * phase_pdf;
  }
  // q_k·Φ_k (q_k = 1 while the leaf samples uniformly).
  double product_weight(std::uint32_t k) const {
    const double q = leaf_.uniform() ? 1.0 : double(leaf_.pdf_coefficient(k));
    const double phi = double(product_->value[k]);
    return q > 0.0 && phi > 0.0 ? q * phi : 0.0;
  }
  // The cell of CDF value u: the first k whose running sum (in the constructor's order)
  // exceeds u·Σ; never a cell of zero weight.
  std::uint32_t product_cell(float u) const {
    const double target = double(u) * product_total_;
    double sum = 0.0;
    std::uint32_t last = 0;
    for (std::uint32_t k = 0; k < leaf_.shape().cells(); ++k) {
      const double w = product_weight(k);
      if (!(w > 0.0)) continue;
      sum += w;
      last = k;
      if (target < sum) return k;
    }
    return last;  // u·Σ rounded up to Σ
  }
  // The product's density in cell k: (q_k·Φ_k / Σ)·N/4π.
  float product_cell_pdf(std::uint32_t k) const {
    return float(product_weight(k) / product_total_) * float(leaf_.shape().cells()) * inv_four_pi;
  }

  leaf_view<Spectrum> leaf_;
  const Phase* phase_;
  glm::vec3 wo_;
  float eps_;  // is0: 1 (all phase sampling)
  const phase_table* product_ = nullptr;
  double product_total_ = 0.0;  // Σ_k q_k·Φ_k
};

}  // namespace smc
