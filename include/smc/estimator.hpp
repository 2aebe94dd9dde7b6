// The SMC estimators of §4.5 (Fig. 2) and eq. 9, with a two-phase API for any renderer:
//
//   auto s = est.begin(x, wo, phase, u);       // const, lock- and allocation-free: one snapshot
//   Spectrum L = my_trace(x, s.direction());   // the renderer's recursion or wavefront queue
//   Spectrum Li = est.finish(s, L, recorder);  // G + (f - g)/p, and the record goes to recorder
//
// In-scatter (eq. 1 on eq. 5): f = L(ω_i)·Φ(ω_o, ω_i), g = g̃(ω_i)/4π, G = ∫ g = mean(c)
// (method.md, "Estimators"). G, g and p are all read in begin() from one vertex_view (one leaf
// state), so each estimate is unbiased whatever the cache learns later (Halton 1962). begin() also
// takes a vertex_view, so several directions can be drawn from one lookup (splitting), and the
// view's pdf(ω) weights next-event samples (MIS, docs/embedding.md).
//
// Ray-marching step (eq. 8-9): over a step with k_t = e^{-σ_t Δ} and k_s = (1 - k_t)·α, one
// sample of the virtual domain Ω_t ∪ Ω_s (measure 1 + 4π) estimates k_t·L_behind + k_s·L_i:
//   G = k_t·g̃(ω_ray) + k_s·mean,   P(Ω_t) ∝ k_t·q(cell of ω_ray), P(Ω_s) ∝ k_s·Σq/N (§4.5).
//
// Strategies (strategy.hpp): is0 samples the phase function, is1 the defensive mixture
// (1 - ε)·p_cache + ε·p_phase (vertex_view.hpp; ε = default_defensive unless given). cv0
// strategies that do not use the cache at all (is0_cv0) record nothing; begin_phase() is that
// plain sample under any strategy, for vertices where the cache does not pay
// (reads_cache() false: not recorded).
//
// Random numbers: three per direction, u ∈ [0, 1)³ (vertex_view::sample); the step estimator
// takes a fourth for its branch.
//
// A non-finite L passed to finish() is not recorded; it is counted through recorder.reject(),
// and finish() returns the snapshot's G (the estimate with a zero residual: finite, 0 for cv0).
// Hardening: a huge finite L whose estimate overflows saturates at ±(largest value) per
// channel; ω_o and the step's ray direction are normalised, zero or NaN ones become +z.
#pragma once

#include "smc/cell_centres.hpp"
#include "smc/phase.hpp"
#include "smc/radiance_cache.hpp"
#include "smc/recorder.hpp"
#include "smc/strategy.hpp"
#include "smc/vertex_view.hpp"

#include <cassert>
#include <cstdint>

namespace smc {

// The leaf of a sample that read no leaf (inscatter_estimator::begin_phase).
inline constexpr std::uint32_t unread_leaf = ~std::uint32_t(0);

namespace detail {

// Mean over channels of v², the squared residual a leaf learns (splitting.hpp).
template <typename Spectrum>
float mean_square(const Spectrum& v) {
  double s = 0.0;
  for (int c = 0; c < channels_of<Spectrum>; ++c) {
    const double x = double(spectrum_traits<Spectrum>::get(v, c));
    s += x * x;
  }
  const double m = s / channels_of<Spectrum>;
  return m < double(std::numeric_limits<float>::max()) ? float(m)
                                                       : std::numeric_limits<float>::max();
}

// finish() = record() + value(), shared by the estimators (CRTP: value() and residual() are
// the derived's).
template <typename Derived, typename Strategy, typename Spectrum>
class recording_estimator {
 public:
  // Fig. 2, second half: the estimate for the traced L; the record (x, ω_i, L) goes to rec.
  template <typename Sample, typename Recorder>
  Spectrum finish(const Sample& s, const Spectrum& L, Recorder& rec) const {
    record(s, L, rec);
    return static_cast<const Derived&>(*this).value(s, L);
  }
  // The record half alone (value() is the estimate half), for renderers that estimate with
  // one L and learn from another. A non-finite L is rejected and counted.
  // A sample that read no leaf (unread_leaf: inscatter_estimator::begin_phase) is not
  // recorded (a non-finite L is still counted).
  template <typename Sample, typename Recorder>
  void record(const Sample& s, const Spectrum& L, Recorder& rec) const {
    if (!is_finite(L)) return rec.reject();
    if (s.leaf == unread_leaf) return;
    if constexpr (Strategy::uses_cache) {
      const Spectrum residual = static_cast<const Derived&>(*this).value(s, L) - s.G;
      rec.template record<Strategy::control_variate>(vertex_record<Spectrum>{
          s.position, s.wi, L, s.g_radiance, s.leaf, s.shape, s.cell, mean_square(residual)});
    }
  }
};

}  // namespace detail

// The snapshot begin() takes for one in-scatter estimate.
template <typename Spectrum>
struct inscatter_sample {
  glm::vec3 position;
  glm::vec3 wo;         // toward the previous vertex
  glm::vec3 wi;         // the direction to trace
  float pdf;            // p(ω_i) > 0
  float phase;          // Φ(ω_o, ω_i)
  Spectrum G;           // ∫ g over the sphere
  Spectrum g_radiance;  // g̃(ω_i), what the record learns with
  std::uint32_t leaf;
  grid_shape shape;
  std::uint32_t cell;
  Spectrum g;  // the control variate at ω_i: g̃/4π, or c_k·Φ(ω_o, ω_k) (phase-aware)
  const glm::vec3& direction() const { return wi; }
  // false for a begin_phase() sample: no leaf read, nothing to record
  bool reads_cache() const { return leaf != unread_leaf; }
  // finish() is affine in L: estimate = offset() + weight()·L. A wavefront renderer can
  // accumulate it forward like emission and throughput (docs/embedding.md).
  Spectrum offset() const { return G - scale(g, 1.0f / pdf); }
  float weight() const { return phase / pdf; }
};

template <typename Strategy, typename Spectrum = glm::vec3>
class inscatter_estimator
    : public detail::recording_estimator<inscatter_estimator<Strategy, Spectrum>, Strategy,
                                         Spectrum> {
 public:
  using cache_type = radiance_cache<Spectrum>;
  using sample = inscatter_sample<Spectrum>;
  template <typename Phase>
  using view_type = vertex_view<Strategy, Spectrum, Phase>;
  static constexpr cv_order order = Strategy::control_variate;

  // phase_aware (beyond the paper; method.md, "Anisotropy"): the control variate becomes the
  // cell-constant g(ω) = c_k·Φ(ω_o, ω_k), G = (4π/N)·Σ_k c_k·Φ(ω_o, ω_k) — exact for any
  // phase function, and close to f = L·Φ where the default g = g̃/4π ignores Φ — and is1
  // samples the product q_k·Φ_k (vertex_view). O(N) per vertex; leaves of more than
  // max_cv_cells cells (or non-power-of-two shapes) keep the defaults. Off for is0_cv0 (no
  // cache).
  explicit inscatter_estimator(const cache_type& cache, float defensive = default_defensive,
                               bool phase_aware = false, std::uint32_t max_cv_cells = 512)
      : cache_(&cache),
        eps_(detail::clamp_defensive(defensive)),
        centres_(phase_aware && Strategy::uses_cache ? max_cv_cells : 0) {}

  float defensive() const { return eps_; }
  bool phase_aware() const { return centres_.find({1, 1}) != nullptr; }
  // The cell centres of the phase-aware control variate and product (empty unless
  // phase_aware()).
  const cell_centre_table& centres() const { return centres_; }
  // Fills t for shape and ω_o (made empty if the shape is not tabulated or too large).
  template <typename Phase>
  void fill(phase_table& t, grid_shape shape, const Phase& phase, const glm::vec3& wo) const {
    const glm::vec3* c = centres_.find(shape);
    t.shape = {0, 0};
    if (!c || shape.cells() > phase_table::capacity) return;
    for (std::uint32_t k = 0; k < shape.cells(); ++k) t.value[k] = phase.eval(wo, c[k]);
    t.shape = shape;
  }
  // (4π/N)·Σ_k c_k·Φ(ω_o, ω_k) over a leaf: ∫ L̃·Φ for the cell-constant L̃ (the phase-aware G),
  // or false if its shape is not tabulated. A table of the leaf's shape (for this ω_o) saves
  // the N phase evaluations.
  template <typename Phase>
  bool phase_integral(const leaf_view<Spectrum>& l, const Phase& phase, const glm::vec3& wo,
                      Spectrum& G, const phase_table* table = nullptr) const {
    const glm::vec3* c = centres_.find(l.shape());
    if (!c) return false;
    Spectrum sum = spectrum_traits<Spectrum>::zero();
    const std::uint32_t N = l.shape().cells();
    if (table && table->shape == l.shape()) {
      for (std::uint32_t k = 0; k < N; ++k) sum = sum + scale(l.coefficient(k), table->value[k]);
    } else {
      for (std::uint32_t k = 0; k < N; ++k)
        sum = sum + scale(l.coefficient(k), phase.eval(wo, c[k]));
    }
    G = scale(sum, four_pi / float(N));
    return true;
  }
  const cache_type& cache() const { return *cache_; }

  // The vertex at x: one leaf lookup (the phase must outlive the view).
  template <typename Phase>
  view_type<Phase> view(const glm::vec3& x, const glm::vec3& wo, const Phase& phase) const {
    return view_type<Phase>(cache_->view(x), phase, wo, eps_);
  }
  template <typename Phase>
  view_type<Phase> view(const glm::vec3&, const glm::vec3&,
                        const Phase&&) const = delete;  // dangles
  // The same, phase-aware: fills `table` with Φ(ω_o, ·) at the leaf's cell centres, which
  // is1 then samples the product q_k·Φ_k with (vertex_view) and begin(x, v, u, &table) reads
  // G from. Not phase-aware (or a shape not tabulated): the view above, `table` made empty.
  // The table must outlive the view.
  template <typename Phase>
  view_type<Phase> view(const glm::vec3& x, const glm::vec3& wo, const Phase& phase,
                        phase_table& table) const {
    const leaf_view<Spectrum> l = cache_->view(x);
    fill(table, l.shape(), phase, safe_normalize(wo));
    return view_type<Phase>(l, phase, wo, eps_, &table);
  }
  template <typename Phase>
  view_type<Phase> view(const glm::vec3&, const glm::vec3&, const Phase&&,
                        phase_table&) const = delete;  // dangles

  // Fig. 2, first half: locate the leaf, draw ω_i, read G and g̃(ω_i) from that one state.
  template <typename Phase>
  sample begin(const glm::vec3& x, const glm::vec3& wo, const Phase& phase,
               const glm::vec3& u) const {
    if constexpr (!Strategy::uses_cache) {
      return begin_phase(x, wo, phase, u);
    } else if (phase_aware()) {
      phase_table table;  // G's Φ_k (is1: and the product's)
      return begin(x, view(x, wo, phase, table), u, &table);
    } else {
      return begin(x, view(x, wo, phase), u);
    }
  }
  // Plain Monte Carlo at x, whatever the strategy: ω_i from the phase function alone, no
  // cache read (G = g = 0, value = L·Φ/p). Such a sample must not be recorded: a renderer
  // uses it where the cache does not pay (docs/method.md, "Heterogeneous media").
  template <typename Phase>
  static sample begin_phase(const glm::vec3& x, const glm::vec3& wo, const Phase& phase,
                            const glm::vec3& u) {
    const glm::vec3 w = safe_normalize(wo);
    const phase_sample ps = phase.sample(w, {u.y, u.z});
    const Spectrum zero = spectrum_traits<Spectrum>::zero();
    return {x,  w, ps.direction, ps.pdf, phase.eval(w, ps.direction), zero, zero, unread_leaf,
            {}, 0, zero};
  }
  // The same from a view of the vertex at x (several draws share one lookup).
  // (table: Φ at the cell centres for v's ω_o, optional; phase-aware only.)
  template <typename Phase>
  sample begin(const glm::vec3& x, const view_type<Phase>& v, const glm::vec3& u,
               const phase_table* table = nullptr) const {
    const auto d = v.sample(u);
    const Spectrum g_radiance = v.control_at(d.st);
    sample s{x,
             v.wo(),
             d.direction,
             d.pdf,
             v.phase(d.direction),
             v.mean(),
             g_radiance,
             v.leaf().node(),
             v.leaf().shape(),
             d.cell,
             scale(g_radiance, inv_four_pi)};
    if constexpr (order != cv_order::none) {
      const leaf_view<Spectrum>& l = v.leaf();
      if (phase_integral(l, v.phase_function(), v.wo(), s.G, table)) {  // phase-aware
        // g from the same Φ values as G (the table's when it was used), so E[g/p] = G
        // exactly whatever phase or ω_o the table was filled with
        const float phi = table && table->shape == l.shape()
                              ? table->value[d.cell]
                              : v.phase(centres_.find(l.shape())[d.cell]);
        s.g = scale(l.coefficient(d.cell), phi);
      }
    }
    return s;
  }

  // G + (f - g)/p with f = L·Φ for the traced L (finish = record + value).
  Spectrum value(const sample& s, const Spectrum& L) const {
    if (!is_finite(L)) return s.G;
    // a huge finite L can overflow float arithmetic: saturate rather than return Inf
    return finite_or(Spectrum(s.G + scale(L, s.phase / s.pdf) - scale(s.g, 1.0f / s.pdf)), s.G);
  }

  // Convenience: begin, trace(x, ω_i) → L, finish.
  template <typename Phase, typename Trace, typename Recorder>
  Spectrum estimate(const glm::vec3& x, const glm::vec3& wo, const Phase& phase, const glm::vec3& u,
                    Trace&& trace, Recorder& rec) const {
    const sample s = begin(x, wo, phase, u);
    return this->finish(s, trace(x, s.direction()), rec);
  }

 private:
  const cache_type* cache_;
  float eps_;
  cell_centre_table centres_;  // empty unless phase-aware
};

// The snapshot of one ray-marching step (eq. 9).
template <typename Spectrum>
struct step_sample {
  bool scattered;      // true: Ω_s (trace ω_i); false: Ω_t (continue along the ray)
  glm::vec3 position;  // where the step's scattering is evaluated
  glm::vec3 wi;        // the direction to trace: ω_i, or the ray's own direction
  float pdf;           // P(Ω_t), or the joint density of Ω_s at ω_i
  float phase;         // Φ(ω_o, ω_i) (scattered only)
  float k_t, k_s;
  Spectrum G;           // k_t·g̃(ω_ray) + k_s·mean
  Spectrum g_radiance;  // g̃ at the traced direction
  std::uint32_t leaf;
  grid_shape shape;
  std::uint32_t cell;
  const glm::vec3& direction() const { return wi; }
  // The factor f/p applies to the traced L: k_s·Φ/p or k_t/P(Ω_t).
  float weight() const { return (scattered ? k_s * phase : k_t) / pdf; }
};

template <typename Strategy, typename Spectrum = glm::vec3>
class step_estimator
    : public detail::recording_estimator<step_estimator<Strategy, Spectrum>, Strategy, Spectrum> {
 public:
  using cache_type = radiance_cache<Spectrum>;
  using sample = step_sample<Spectrum>;
  static constexpr cv_order order = Strategy::control_variate;

  explicit step_estimator(const cache_type& cache, float defensive = default_defensive)
      : cache_(&cache), eps_(detail::clamp_defensive(defensive)) {}

  // One step at x of a ray travelling along `dir` (unit). u.x picks the branch, (u.y, u.z, u.w)
  // are the direction's three numbers (vertex_view::sample).
  template <typename Phase>
  sample begin(const glm::vec3& x, const glm::vec3& dir_in, float k_t, float k_s,
               const Phase& phase, const glm::vec4& u) const {
    assert(k_t >= 0.0f && k_s >= 0.0f);
    const glm::vec3 dir = safe_normalize(dir_in);
    const glm::vec3 wo = -dir;
    const Spectrum zero = spectrum_traits<Spectrum>::zero();
    const float sum = k_t + k_s;
    const float pt_analog = sum > 0.0f ? k_t / sum : 1.0f;  // is0: ∝ k_t and k_s
    const glm::vec3 ud{u.y, u.z, u.w};
    if constexpr (!Strategy::uses_cache) {
      if (u.x < pt_analog) return {false, x, dir, pt_analog, 0.0f, k_t, k_s, zero, zero, 0, {}, 0};
      const phase_sample ps = phase.sample(wo, {u.z, u.w});
      return {true,
              x,
              ps.direction,
              (1.0f - pt_analog) * ps.pdf,
              phase.eval(wo, ps.direction),
              k_t,
              k_s,
              zero,
              zero,
              0,
              {},
              0};
    } else {
      const vertex_view<Strategy, Spectrum, Phase> v(cache_->view(x), phase, wo, eps_);
      const leaf_view<Spectrum>& c = v.leaf();
      const glm::vec2 st_ray = direction_to_st(dir);
      const std::uint32_t cell_ray = cell_of(st_ray, c.shape());
      const Spectrum g_ray = v.control_at(st_ray);
      const Spectrum G = scale(g_ray, k_t) + scale(v.mean(), k_s);
      // P(Ω_t) of the cache's choice: masses k_t·q(ω_ray) and k_s·Σq/N, i.e. in proportion
      // k_t·p_cache(ω_ray) : k_s/4π (§4.5)
      float pt_cache = pt_analog;
      if (Strategy::importance_sampling && !c.uniform()) {
        const float m_t = k_t * c.cell_pdf(cell_ray), m_s = k_s * inv_four_pi;
        if (m_t + m_s > 0.0f) pt_cache = m_t / (m_t + m_s);
      }
      const float eps = Strategy::importance_sampling ? eps_ : 1.0f;  // is0: analog only
      const float pt = (1.0f - eps) * pt_cache + eps * pt_analog;
      if (u.x < pt)
        return {false, x, dir, pt, 0.0f, k_t, k_s, G, g_ray, c.node(), c.shape(), cell_ray};
      // Ω_s: the joint density is (1 - P_t)·p(ω) with p the mixture whose cache weight is
      // (1-ε)(1-P_t^cache) / (1 - P_t): sampled as that two-component mixture
      const float w_cache = (1.0f - eps) * (1.0f - pt_cache), w_phase = eps * (1.0f - pt_analog);
      const float e = w_cache + w_phase > 0.0f ? w_phase / (w_cache + w_phase) : 1.0f;
      const vertex_view<Strategy, Spectrum, Phase> vs(c, phase, wo, e);
      const auto d = vs.sample(ud);
      return {true,      x,     d.direction, (1.0f - pt) * d.pdf, phase.eval(wo, d.direction),
              k_t,       k_s,   G,           vs.control_at(d.st), c.node(),
              c.shape(), d.cell};
    }
  }

  // G + (f - g)/p over the virtual domain (finish = record + value, from the base).
  Spectrum value(const sample& s, const Spectrum& L) const {
    if (!is_finite(L)) return s.G;
    const Spectrum v =
        s.G + (s.scattered ? scale(Spectrum(scale(L, s.phase) - scale(s.g_radiance, inv_four_pi)),
                                   s.k_s / s.pdf)
                           : scale(Spectrum(L - s.g_radiance), s.k_t / s.pdf));
    return finite_or(v, s.G);
  }

  template <typename Phase, typename Trace, typename Recorder>
  Spectrum estimate(const glm::vec3& x, const glm::vec3& dir, float k_t, float k_s,
                    const Phase& phase, const glm::vec4& u, Trace&& trace, Recorder& rec) const {
    const sample s = begin(x, dir, k_t, k_s, phase, u);
    return this->finish(s, trace(x, s), rec);
  }

 private:
  const cache_type* cache_;
  float eps_;
};

}  // namespace smc
