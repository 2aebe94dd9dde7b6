// One cached vertex (§4.5, Fig. 2): the integral I = ∫ L(ω)·Φ(ω_o, ω) dω of the radiance L
// arriving at x against a known lobe Φ (a phase function, or the Lambertian max(0, n·ω)/π of
// a surface), and everything the cache contributes to its estimate G + (f - g)/p, f = L·Φ:
//   p(ω): the strategy's density (sample/pdf, a sample_x / x_pdf pair: pdf(ω) is the density
//         sample() draws ω with, for any ω, so next-event samples can be weighted against it);
//   g(ω): the control variate of f (control), G = ∫ g exact (integral);
//   g̃(ω): the cache's radiance of the strategy's order, what a record learns with
//         (cached_radiance_at).
// The form is fixed at construction (docs/method.md, "The vertex distribution"):
//   lobe:    p = p_lobe, g = 0;
//   cache:   p = (1 - ε)·p_cache + ε·p_lobe, g = g̃/4π, G = the leaf's mean (the paper's);
//   product: given Φ_k = Φ(ω_o, ω_k) at the cell centres (a lobe_table for the leaf's shape),
//            p_cache becomes p_k ∝ q_k·Φ_k and g = c_k·Φ_k, G = (4π/N)·Σ_k c_k·Φ_k: exact for
//            any lobe, because every cell has solid angle 4π/N (docs/method.md, "Anisotropy").
//            O(N) per vertex.
//   harmonic: for a zonal lobe (moments()) and a leaf with its spherical-harmonic projection
//            P_lm: g = (L_SH + δ)·Φ with L_SH = Σ P_lm·Y_lm and δ = g̃(axis) - L_SH(axis) (the
//            projection shifted to the cache's value where a sharp lobe peaks), G = Σ a_l·P_lm·
//            Y_lm(axis) + a_0·δ, exact by Funk-Hecke; p the mixture with ε raised for sharp lobes.
//            O(1) per vertex (docs/method.md, "Anisotropy: the harmonic control variate").
// is0 strategies sample p_lobe (ε = 1); cv0 strategies have g = G = 0.
//
// A distribution reads its leaf and its table while it lives: it is valid until the cache next
// changes (an immediate record, a stage boundary) and until its table is refilled; debug builds
// assert both (leaf_view::current(), lobe_table::generation). Any number of directions can be
// drawn from one distribution (splitting).
#pragma once

#include "smc/cell_centres.hpp"
#include "smc/phase.hpp"
#include "smc/snapshot.hpp"
#include "smc/spherical_harmonics.hpp"
#include "smc/strategy.hpp"

#include <cassert>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <optional>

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

// The defensive mixture weight ε of is1 when none is given: it bounds every importance weight
// Φ/p by 1/ε (docs/method.md, "Estimators").
inline constexpr float default_defensive = 0.1f;
// The least ε of the product form: the lobe alone covers the parts of cells whose centre has
// a zero factor (a lobe with zeros, a surface's horizon).
inline constexpr float min_product_defensive = 1e-3f;

enum class vertex_form { lobe, cache, product, harmonic };

// The harmonic form's ε from the lobe's moments (docs/results.md, "Anisotropy: the harmonic
// control variate"): the cache's density ignores Φ, and with g = (L_SH + δ)·Φ the residual
// follows Φ, so a lobe whose sharpness a = max(|a_1|, |a_2|) is at least 0.1 is sampled alone
// (ε = 1, measured best at g = 0.1 … 0.9 and -0.3); below, ε = max(given ε, 10·a).
inline float harmonic_defensive(float eps, const zonal_moments& m) {
  const float a1 = std::abs(m.a[1]), a2 = std::abs(m.a[2]);
  const float a = 10.0f * (a1 > a2 ? a1 : a2);
  return eps > a ? eps : (a < 1.0f ? a : 1.0f);
}

// Φ(ω_o, ω_k) at the cell centres of one shape for one lobe and ω_o: the caller's scratch,
// filled once for many vertices of the same ω_o (a ray segment's knots and forced points).
struct lobe_table {
  static constexpr std::uint32_t capacity = 512;
  grid_shape shape{0, 0};        // empty
  glm::vec3 wo{0.0f};            // the ω_o it was filled for
  std::uint64_t generation = 0;  // counts the fills: a distribution on an older one is stale
  float value[capacity];

  bool fits(grid_shape g) const { return shape == g && g.cells() > 0; }
  bool fits(grid_shape g, const glm::vec3& w) const { return fits(g) && wo == w; }
  // Fills the table for shape g, or leaves it empty if g has no centres or is too large.
  template <typename Lobe>
  void fill(const cell_centre_table& centres, grid_shape g, const Lobe& lobe, const glm::vec3& w) {
    const glm::vec3* c = centres.find(g);
    ++generation;
    shape = {0, 0};
    if (!c || g.cells() > capacity) return;
    for (std::uint32_t k = 0; k < g.cells(); ++k) value[k] = lobe.eval(w, c[k]);
    shape = g;
    wo = w;
  }
};

// (4π/N)·Σ_k c_k·Φ_k over a leaf, Φ_k = phi(k): ∫ g̃·Φ for the cell-constant g̃ (the product
// form's G, and a phase-aware ray knot's value).
template <typename Spectrum, typename Phi>
Spectrum cell_constant_integral(const leaf_view<Spectrum>& l, Phi&& phi) {
  Spectrum sum = spectrum_traits<Spectrum>::zero();
  const std::uint32_t N = l.shape().cells();
  for (std::uint32_t k = 0; k < N; ++k) sum = sum + scale(l.coefficient(k), phi(k));
  return scale(sum, four_pi / float(N));
}

template <typename Strategy, typename Spectrum, typename Lobe>
class vertex_distribution {
 public:
  using spectrum = Spectrum;
  static constexpr cv_order order = Strategy::control_variate;

  // A trace direction and where it falls in the leaf's grid.
  struct sample_result {
    glm::vec3 direction;      // ω_i, unit
    glm::vec2 st;             // its (s, t) in the leaf's grid
    std::uint32_t cell;       // its cell
    float pdf;                // p(ω_i) > 0
    float lobe_pdf = 0.0f;    // p_lobe(ω_i)
    float cache_pdf = -1.0f;  // p_cache(ω_i) where sample() had it (< 0: not computed)
  };

  // The cache form, or, with a table that fits the leaf's shape, the product form. The lobe and
  // the table must outlive the distribution.
  vertex_distribution(leaf_view<Spectrum> leaf, const Lobe& lobe, const glm::vec3& wo,
                      float defensive, const lobe_table* table = nullptr)
      : vertex_distribution(
            leaf, lobe, wo, defensive,
            table && table->fits(leaf.shape()) ? vertex_form::product : vertex_form::cache, table) {
  }
  // An explicit form (product: with a table that fits the leaf's shape, else the cache form).
  vertex_distribution(leaf_view<Spectrum> leaf, const Lobe& lobe, const glm::vec3& wo,
                      float defensive, vertex_form form, const lobe_table* table)
      : leaf_(leaf),
        lobe_(&lobe),
        wo_(safe_normalize(wo)),
        form_(resolve(form, leaf, table)),
        eps_(Strategy::importance_sampling && form != vertex_form::lobe
                 ? detail::clamp_defensive(defensive)
                 : 1.0f),
        G_(spectrum_traits<Spectrum>::zero()) {
    if (form_ == vertex_form::cache) {
      if constexpr (order != cv_order::none) G_ = leaf_.mean();
      return;
    }
    if (form_ == vertex_form::harmonic) {
      if constexpr (has_zonal_moments_v<Lobe>) init_harmonic();
      return;
    }
    if (form_ != vertex_form::product) return;
    table_ = table;
    table_generation_ = table->generation;
    if constexpr (order != cv_order::none)
      G_ = cell_constant_integral(leaf_, [this](std::uint32_t k) { return table_->value[k]; });
    if (!(eps_ < 1.0f)) return;  // is0 (or ε = 1): p_lobe
    if constexpr (Strategy::importance_sampling) {
      double total = 0.0;
      for (std::uint32_t k = 0; k < leaf_.shape().cells(); ++k) total += product_weight(k);
      product_total_ = total;
      // a cell whose centre has Φ = 0 gets no product samples, and Φ may be > 0 elsewhere in
      // it; an empty product leaves the lobe alone
      const bool empty = !(total > 0.0) || !(total < std::numeric_limits<double>::infinity());
      eps_ = empty ? 1.0f : (eps_ > min_product_defensive ? eps_ : min_product_defensive);
    }
  }
  vertex_distribution(leaf_view<Spectrum>, const Lobe&&, const glm::vec3&, float,
                      const lobe_table* = nullptr) = delete;  // dangles
  vertex_distribution(leaf_view<Spectrum>, const Lobe&&, const glm::vec3&, float, vertex_form,
                      const lobe_table*) = delete;  // dangles

  const leaf_view<Spectrum>& leaf() const { return leaf_; }
  const Lobe& lobe() const { return *lobe_; }
  const glm::vec3& wo() const { return wo_; }
  vertex_form form() const { return form_; }
  // ε of the mixture (1: the lobe alone).
  float defensive() const { return eps_; }
  // The vertex policy's mixture weight (vertex_policy.hpp): from now on ω is drawn with ε = eps
  // (1: the lobe alone, lobe sampling; ε_b: the blend), and strategy_pdf() still gives the
  // strategy's mixture density.
  vertex_distribution& sample_with(float eps) {
    assert(eps > 0.0f && eps <= 1.0f);
    if (mix_eps_ < 0.0f) mix_eps_ = eps_;
    eps_ = eps;
    return *this;
  }
  vertex_distribution& sample_lobe() { return sample_with(1.0f); }
  // ε of the strategy's mixture (defensive() unless sample_with() was called).
  float strategy_defensive() const { return mix_eps_ < 0.0f ? eps_ : mix_eps_; }
  // The strategy's mixture density at a sample (its pdf unless sample_with() was called).
  float strategy_pdf(const sample_result& s) const {
    return mix_eps_ < 0.0f ? s.pdf : pdf_with(s, mix_eps_);
  }
  // The mixture density with weight eps at a sample (no second tree lookup where sample()
  // already read p_cache there).
  float pdf_with(const sample_result& s, float eps) const {
    if (!(eps < 1.0f)) return s.lobe_pdf;
    return mix(s.cache_pdf >= 0.0f ? s.cache_pdf : cache_pdf(s.cell), s.lobe_pdf, eps);
  }
  // true: p_cache is the product q_k·Φ_k
  bool product() const { return form_ == vertex_form::product && eps_ < 1.0f; }
  // false once the cache has changed or the table been refilled since construction.
  bool current() const {
    return leaf_.current() && (!table_ || table_->generation == table_generation_);
  }

  // Φ(ω_o, ω).
  float factor(const glm::vec3& w) const { return lobe_->eval(wo_, w); }

  // G = ∫ g (g and G times the control weight β).
  Spectrum integral() const { return beta_ == 1.0f ? G_ : scale(G_, beta_); }
  // g at a sample of this distribution, and at any direction.
  Spectrum control(const sample_result& s) const {
    return form_ == vertex_form::cache ? control(s, cached_radiance_at(s.st)) : control(s, {});
  }
  // The same given g̃ at the sample (cached_radiance_at(s.st)), which the cache form reads.
  Spectrum control(const sample_result& s, const Spectrum& cached) const {
    const Spectrum g = unweighted_control(s, cached);
    return beta_ == 1.0f ? g : scale(g, beta_);
  }
  // The vertex policy's control weight β ∈ [0, 1] (vertex_policy.hpp): g and G become β·g and
  // β·G (still exact: ∫ β·g = β·G); 1 is the form's own control variate.
  vertex_distribution& weight_control(float beta) {
    assert(beta >= 0.0f && beta <= 1.0f);
    beta_ = beta;
    return *this;
  }
  float control_weight() const { return beta_; }
  // The vertex policy's choice applied to this distribution (inscatter_estimator), or none.
  void set_use(vertex_use u) { use_ = u; }
  const std::optional<vertex_use>& use() const { return use_; }
  // G and g before β (what the policy learns from).
  const Spectrum& unweighted_integral() const { return G_; }
  Spectrum unweighted_control(const sample_result& s, const Spectrum& cached) const {
    assert(current());
    assert(s.cell < leaf_.shape().cells());
    if constexpr (order == cv_order::none) {
      return spectrum_traits<Spectrum>::zero();
    } else if (form_ == vertex_form::product) {
      return scale(leaf_.coefficient(s.cell), table_->value[s.cell]);
    } else if (form_ == vertex_form::harmonic) {
      return harmonic_control(s);
    } else if (form_ == vertex_form::cache) {
      return scale(cached, inv_four_pi);
    } else {
      return spectrum_traits<Spectrum>::zero();
    }
  }
  Spectrum control(const glm::vec3& w) const {
    const glm::vec2 st = direction_to_st(w);
    return control(sample_result{w, st, cell_of(st, leaf_.shape()), 0.0f});
  }
  // g̃ of the strategy's order at (s, t) (0 for cv0): the value a record learns with.
  Spectrum cached_radiance_at(const glm::vec2& st) const {
    assert(current());
    return leaf_.template cached_radiance_at<order>(st);
  }

  // Draws ω_i from u ∈ [0, 1)³: u.x chooses the mixture component and, for the cache, the
  // cell; (u.y, u.z) the point inside the cell or the lobe's two numbers.
  sample_result sample(const glm::vec3& u) const {
    assert(current());
    const glm::vec2 uv{u.y, u.z};
    if (eps_ < 1.0f && !(u.x < eps_)) {  // the cache component
      const float ux = eps_ > 0.0f ? detail::remap(u.x, eps_, 1.0f - eps_) : u.x;
      if (form_ == vertex_form::product) {
        const std::uint32_t k = product_cell(ux);
        const glm::vec2 st = sample_cell_st(k, leaf_.shape(), uv);
        const glm::vec3 w = st_to_direction(st);
        const float lobe = lobe_->pdf(wo_, w), pc = product_cell_pdf(k);
        return {w, st, k, mix(pc, lobe, eps_), lobe, pc};
      }
      const auto s = leaf_.sample({ux, u.y, u.z});
      const float lobe = lobe_->pdf(wo_, s.direction);
      const float p = eps_ > 0.0f ? mix(s.pdf, lobe, eps_) : s.pdf;
      return {s.direction, s.st, s.cell, p, lobe, s.pdf};
    }
    const phase_sample ps = lobe_->sample(wo_, uv);
    const glm::vec2 st = direction_to_st(ps.direction);
    const std::uint32_t cell = cell_of(st, leaf_.shape());
    if (!(eps_ < 1.0f)) return {ps.direction, st, cell, ps.pdf, ps.pdf};
    const float pc = cache_pdf(cell);
    return {ps.direction, st, cell, mix(pc, ps.pdf, eps_), ps.pdf, pc};
  }

  // The density sample() draws ω with.
  float pdf(const glm::vec3& w) const {
    assert(current());
    return mixture(cell_of_direction(w, leaf_.shape()), lobe_->pdf(wo_, w));
  }

 private:
  static vertex_form resolve(vertex_form form, const leaf_view<Spectrum>& leaf,
                             const lobe_table* table) {
    if (form == vertex_form::product && !(table && table->fits(leaf.shape())))
      return vertex_form::cache;
    if (form == vertex_form::harmonic && !(has_zonal_moments_v<Lobe> && leaf.harmonics()))
      return vertex_form::cache;
    return form;
  }
  // G = a_0·g̃(axis) + Σ_lm (a_l - a_0)·P_lm·Y_lm(axis) = ∫ (L_SH + δ)·Φ (Funk-Hecke; a_0 = ∫ Φ,
  // 1 up to rounding) and δ = g̃(axis) - L_SH(axis), g̃ of the strategy's order.
  void init_harmonic() {
    zonal_ = lobe_->moments(wo_);
    if (eps_ < 1.0f) eps_ = harmonic_defensive(eps_, zonal_);
    if constexpr (order != cv_order::none) {
      const Spectrum* P = leaf_.harmonics();
      float y[sh_terms];
      sh_basis(zonal_.axis, y);
      Spectrum at = scale(P[0], y[0]), conv = spectrum_traits<Spectrum>::zero();
      for (int i = 1; i < sh_terms; ++i) {
        at = at + scale(P[i], y[i]);
        conv = conv + scale(P[i], (zonal_.a[sh_band(i)] - zonal_.a[0]) * y[i]);
      }
      const Spectrum cached = leaf_.template cached_radiance<order>(zonal_.axis);
      G_ = scale(cached, zonal_.a[0]) + conv;
      delta_ = cached - at;
    }
  }

  // g(ω) = (L_SH(ω) + δ)·Φ(ω).
  Spectrum harmonic_control(const sample_result& s) const {
    float y[sh_terms];
    sh_basis(s.direction, y);
    return scale(Spectrum(sh_evaluate(leaf_.harmonics(), y) + delta_), factor(s.direction));
  }
  float mixture(std::uint32_t cell, float lobe_pdf) const { return mixture(cell, lobe_pdf, eps_); }
  float mixture(std::uint32_t cell, float lobe_pdf, float eps) const {
    if (!(eps < 1.0f)) return lobe_pdf;
    return mix(cache_pdf(cell), lobe_pdf, eps);
  }
  // p_cache of a cell: the product's q_k·Φ_k share or the leaf's own.
  float cache_pdf(std::uint32_t cell) const {
    return form_ == vertex_form::product ? product_cell_pdf(cell) : leaf_.cell_pdf(cell);
  }
  static float mix(float pc, float lobe_pdf, float eps) {
    return (1.0f - eps) * pc + eps * lobe_pdf;
  }
  // q_k·Φ_k (q_k = 1 while the leaf samples uniformly).
  double product_weight(std::uint32_t k) const {
    const double q = leaf_.uniform() ? 1.0 : double(leaf_.pdf_coefficient(k));
    const double phi = double(table_->value[k]);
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
  const Lobe* lobe_;
  glm::vec3 wo_;
  vertex_form form_;
  float eps_;                      // 1: the lobe alone
  float mix_eps_ = -1.0f;          // the strategy's ε after sample_lobe() (< 0: not called)
  float beta_ = 1.0f;              // the control weight (weight_control)
  std::optional<vertex_use> use_;  // the policy's use it follows (set_use)
  Spectrum G_;
  const lobe_table* table_ = nullptr;
  std::uint64_t table_generation_ = 0;
  double product_total_ = 0.0;  // Σ_k q_k·Φ_k
  zonal_moments zonal_{};       // harmonic: the lobe's axis and moments
  Spectrum delta_{};            // harmonic: δ = g̃(axis) - L_SH(axis)
};

}  // namespace smc
