// The SMC estimators of §4.5 (Fig. 2) and eq. 9, with a two-phase API for any renderer:
//
//   auto s = est.begin(x, wo, phase, u);       // const, lock- and allocation-free: one snapshot
//   Spectrum L = my_trace(x, s.direction());   // the renderer's recursion or wavefront queue
//   Spectrum Li = est.finish(s, L, recorder);  // G + (f - g)/p, and the record goes to recorder
//
// In-scatter (eq. 1 on eq. 5): f = L(ω_i)·Φ(ω_o, ω_i), g = g̃(ω_i)/4π, G = ∫ g = mean(c)
// (method.md §1, §6). G, g and p are all read in begin() from the leaf's state at that moment,
// so each estimate is unbiased whatever the cache learns later (Halton 1962).
//
// Ray-marching step (eq. 8-9): over a step with k_t = e^{-σ_t Δ} and k_s = (1 - k_t)·α, one
// sample of the virtual domain Ω_t ∪ Ω_s (measure 1 + 4π) estimates k_t·L_behind + k_s·L_i:
//   G = k_t·g̃(ω_ray) + k_s·mean,   P(Ω_t) ∝ k_t·q(cell of ω_ray), P(Ω_s) ∝ k_s·Σq/N (§4.5).
//
// Strategies (strategy.hpp): is0 samples the phase function, is1 the cache's PDF; with
// `defensive` = ε > 0, is1 samples the mixture (1 - ε)·p_cache + ε·p_phase and divides by the
// mixture's density, which keeps it unbiased and bounds the weight by 1/ε relative to phase
// sampling. cv0 strategies that do not use the cache at all (is0_cv0) record nothing.
//
// A non-finite L passed to finish() is not recorded; it is counted through recorder.reject(),
// and finish() returns the snapshot's G (the estimate with a zero residual: finite, 0 for cv0).
//
// Hardening: a huge finite L whose estimate overflows float saturates at ±(largest float)
// per channel; ω_o and the step's ray direction are normalised, zero or NaN ones become +z.
#pragma once

#include "smc/phase.hpp"
#include "smc/radiance_cache.hpp"
#include "smc/recorder.hpp"
#include "smc/strategy.hpp"

#include <cassert>
#include <cstdint>

namespace smc {

namespace detail {

// g̃ of order O at (s, t) in a leaf (0 for cv0).
template <cv_order O, typename Cache>
typename Cache::spectrum control_at(const Cache& c, const glm::vec2& st) {
  return c.template radiance_at<O>(st);
}

// A trace direction drawn in one leaf, with its (s, t), cell and density.
struct direction_draw {
  glm::vec3 direction;
  glm::vec2 st;
  std::uint32_t cell;
  float pdf;
};

inline float remap(float u, float lo, float width) {
  const float v = (u - lo) / width;
  return v < one_minus_epsilon ? (v > 0.0f ? v : 0.0f) : one_minus_epsilon;
}

// Draws ω_i: is1 from the mixture (1 - ε)·cache + ε·phase, is0 from the phase function.
template <bool IS, typename Cache, typename Phase>
direction_draw draw_direction(const Cache& c, const Phase& phase, const glm::vec3& wo, glm::vec2 u,
                              float eps) {
  if constexpr (IS) {
    if (!(u.x < eps)) {  // the cache component
      if (eps > 0.0f) u.x = remap(u.x, eps, 1.0f - eps);
      const auto s = c.sample(u);
      const float p = eps > 0.0f ? (1.0f - eps) * s.pdf + eps * phase.pdf(wo, s.direction) : s.pdf;
      return {s.direction, s.st, s.cell, p};
    }
    u.x = remap(u.x, 0.0f, eps);
    const phase_sample ps = phase.sample(wo, u);
    const glm::vec2 st = direction_to_st(ps.direction);
    const std::uint32_t cell = cell_of(st, c.shape());
    return {ps.direction, st, cell, (1.0f - eps) * c.cell_pdf(cell) + eps * ps.pdf};
  } else {
    const phase_sample ps = phase.sample(wo, u);
    const glm::vec2 st = direction_to_st(ps.direction);
    return {ps.direction, st, cell_of(st, c.shape()), ps.pdf};
  }
}

// finish() = record() + value(), shared by the estimators (CRTP: value() is the derived's).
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
  template <typename Sample, typename Recorder>
  void record(const Sample& s, const Spectrum& L, Recorder& rec) const {
    if (!is_finite(L)) return rec.reject();
    if constexpr (Strategy::uses_cache)
      rec.template record<Strategy::control_variate>(
          vertex_record<Spectrum>{s.position, s.wi, L, s.g_radiance, s.leaf, s.shape, s.cell});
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
  Spectrum g_radiance;  // g̃(ω_i); the control variate is g = g̃/4π
  std::uint32_t leaf;
  grid_shape shape;
  std::uint32_t cell;
  const glm::vec3& direction() const { return wi; }
  // finish() is affine in L: estimate = offset() + weight()·L. A wavefront renderer can
  // accumulate it forward like emission and throughput (docs/embedding.md).
  Spectrum offset() const { return G - g_radiance * (inv_four_pi / pdf); }
  float weight() const { return phase / pdf; }
};

template <typename Strategy, typename Spectrum = glm::vec3>
class inscatter_estimator
    : public detail::recording_estimator<inscatter_estimator<Strategy, Spectrum>, Strategy,
                                         Spectrum> {
 public:
  using cache_type = radiance_cache<Spectrum>;
  using sample = inscatter_sample<Spectrum>;
  static constexpr cv_order order = Strategy::control_variate;

  explicit inscatter_estimator(const cache_type& cache, float defensive = 0.0f)
      : cache_(&cache), eps_(defensive > 0.0f ? (defensive < 1.0f ? defensive : 1.0f) : 0.0f) {}

  float defensive() const { return eps_; }

  // Fig. 2, first half: locate the leaf, draw ω_i, read G and g̃(ω_i) from that one state.
  template <typename Phase>
  sample begin(const glm::vec3& x, const glm::vec3& wo_in, const Phase& phase,
               const glm::vec2& u) const {
    const glm::vec3 wo = safe_normalize(wo_in);  // non-unit is fine; zero or NaN → +z
    if constexpr (!Strategy::uses_cache) {
      const phase_sample ps = phase.sample(wo, u);
      const Spectrum zero = spectrum_traits<Spectrum>::zero();
      return {x, wo, ps.direction, ps.pdf, phase.eval(wo, ps.direction), zero, zero, 0, {}, 0};
    } else {
      const std::uint32_t n = cache_->leaf_at(x);
      const auto& c = cache_->leaf(n);
      const detail::direction_draw d =
          detail::draw_direction<Strategy::importance_sampling>(c, phase, wo, u, eps_);
      const Spectrum G = order == cv_order::none ? spectrum_traits<Spectrum>::zero() : c.mean();
      return {x,
              wo,
              d.direction,
              d.pdf,
              phase.eval(wo, d.direction),
              G,
              detail::control_at<order>(c, d.st),
              n,
              c.shape(),
              d.cell};
    }
  }

  // G + (f - g)/p with f = L·Φ, g = g̃/4π for the traced L (finish = record + value).
  Spectrum value(const sample& s, const Spectrum& L) const {
    if (!is_finite(L)) return s.G;
    // a huge finite L can overflow float arithmetic: saturate rather than return Inf
    return finite_or(Spectrum(s.G + (L * s.phase - s.g_radiance * inv_four_pi) / s.pdf), s.G);
  }

  // Convenience: begin, trace(x, ω_i) → L, finish.
  template <typename Phase, typename Trace, typename Recorder>
  Spectrum estimate(const glm::vec3& x, const glm::vec3& wo, const Phase& phase, const glm::vec2& u,
                    Trace&& trace, Recorder& rec) const {
    const sample s = begin(x, wo, phase, u);
    return this->finish(s, trace(x, s.direction()), rec);
  }

 private:
  const cache_type* cache_;
  float eps_;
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

  explicit step_estimator(const cache_type& cache, float defensive = 0.0f)
      : cache_(&cache), eps_(defensive > 0.0f ? (defensive < 1.0f ? defensive : 1.0f) : 0.0f) {}

  // One step at x of a ray travelling along `dir` (unit). u.x picks the branch (and the
  // mixture component), (u.y, u.z) the direction.
  template <typename Phase>
  sample begin(const glm::vec3& x, const glm::vec3& dir_in, float k_t, float k_s,
               const Phase& phase, const glm::vec3& u) const {
    assert(k_t >= 0.0f && k_s >= 0.0f);
    const glm::vec3 dir = safe_normalize(dir_in);
    const glm::vec3 wo = -dir;
    const Spectrum zero = spectrum_traits<Spectrum>::zero();
    const float sum = k_t + k_s;
    const float pt_analog = sum > 0.0f ? k_t / sum : 1.0f;  // is0: ∝ k_t and k_s
    const glm::vec2 ud{u.y, u.z};
    if constexpr (!Strategy::uses_cache) {
      if (u.x < pt_analog) return {false, x, dir, pt_analog, 0.0f, k_t, k_s, zero, zero, 0, {}, 0};
      const phase_sample ps = phase.sample(wo, ud);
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
      const std::uint32_t n = cache_->leaf_at(x);
      const auto& c = cache_->leaf(n);
      const glm::vec2 st_ray = direction_to_st(dir);
      const std::uint32_t cell_ray = cell_of(st_ray, c.shape());
      const Spectrum g_ray = detail::control_at<order>(c, st_ray);
      const Spectrum G = order == cv_order::none ? zero : g_ray * k_t + c.mean() * k_s;
      // P(Ω_t) of the cache component: masses k_t·q(ω_ray) and k_s·Σq/N (§4.5)
      float pt_cache = pt_analog;
      if (Strategy::importance_sampling && !c.uses_uniform_pdf()) {
        const auto& q = c.pdf_coefficients();
        const float m_t = k_t * float(q.leaf(cell_ray));
        const float m_s = k_s * float(q.total()) / float(c.cells());
        if (m_t + m_s > 0.0f) pt_cache = m_t / (m_t + m_s);
      }
      const float eps = Strategy::importance_sampling ? eps_ : 1.0f;  // is0: analog only
      const float pt = (1.0f - eps) * pt_cache + eps * pt_analog;
      if (u.x < pt) return {false, x, dir, pt, 0.0f, k_t, k_s, G, g_ray, n, c.shape(), cell_ray};
      // Ω_s: the joint density is (1-ε)(1-P_t^cache)·p_cache(ω) + ε(1-P_t^analog)·p_phase(ω)
      const float w_cache = (1.0f - eps) * (1.0f - pt_cache), w_phase = eps * (1.0f - pt_analog);
      const float v = detail::remap(u.x, pt, 1.0f - pt);
      detail::direction_draw d;
      if (v * (w_cache + w_phase) < w_cache) {
        const auto s = c.sample(ud);
        d = {s.direction, s.st, s.cell, 0.0f};
      } else {
        const phase_sample ps = phase.sample(wo, ud);
        d.direction = ps.direction;
        d.st = direction_to_st(ps.direction);
        d.cell = cell_of(d.st, c.shape());
      }
      const float p_cache = w_cache > 0.0f ? c.cell_pdf(d.cell) : 0.0f;
      d.pdf = w_cache * p_cache + w_phase * phase.pdf(wo, d.direction);
      return {true,
              x,
              d.direction,
              d.pdf,
              phase.eval(wo, d.direction),
              k_t,
              k_s,
              G,
              detail::control_at<order>(c, d.st),
              n,
              c.shape(),
              d.cell};
    }
  }

  // G + (f - g)/p over the virtual domain (finish = record + value, from the base).
  Spectrum value(const sample& s, const Spectrum& L) const {
    if (!is_finite(L)) return s.G;
    const Spectrum v =
        s.G + (s.scattered ? (L * s.phase - s.g_radiance * inv_four_pi) * (s.k_s / s.pdf)
                           : (L - s.g_radiance) * (s.k_t / s.pdf));
    return finite_or(v, s.G);
  }

  template <typename Phase, typename Trace, typename Recorder>
  Spectrum estimate(const glm::vec3& x, const glm::vec3& dir, float k_t, float k_s,
                    const Phase& phase, const glm::vec3& u, Trace&& trace, Recorder& rec) const {
    const sample s = begin(x, dir, k_t, k_s, phase, u);
    return this->finish(s, trace(x, s), rec);
  }

 private:
  const cache_type* cache_;
  float eps_;
};

}  // namespace smc
