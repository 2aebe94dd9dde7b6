// The SMC estimators of §4.5 (Fig. 2) and eq. 9, with a two-phase API for any renderer:
//
//   auto s = est.begin(x, wo, phase, u);       // const, lock- and allocation-free: one leaf state
//   Spectrum L = my_trace(x, s.direction());   // the renderer's recursion or wavefront queue
//   Spectrum Li = est.finish(s, L, recorder);  // G + (f - g)/p, and the record goes to recorder
//
// In-scatter (eq. 1 on eq. 5): f = L(ω_i)·Φ(ω_o, ω_i), with p, g and G from one
// vertex_distribution (docs/method.md, "The vertex distribution"), so each estimate is unbiased
// whatever the cache learns later (Halton 1962). begin() also takes a distribution, so several
// directions can be drawn from one lookup (splitting), and its pdf(ω) weights next-event
// samples (MIS, docs/embedding.md).
//
// Ray-marching step (eq. 8-9): over a step with k_t = e^{-σ_t Δ} and k_s = (1 - k_t)·α, one
// sample of the virtual domain Ω_t ∪ Ω_s (measure 1 + 4π) estimates k_t·L_behind + k_s·L_i:
//   G = k_t·g̃(ω_ray) + k_s·mean,   P(Ω_t) ∝ k_t·q(cell of ω_ray), P(Ω_s) ∝ k_s·Σq/N (§4.5).
//
// Strategies (strategy.hpp): is0 samples the phase function, is1 the defensive mixture
// (1 - ε)·p_cache + ε·p_phase (ε = default_defensive unless given). cv0 strategies that do not
// use the cache at all (is0_cv0) record nothing; begin_phase() is that plain sample under any
// strategy, for vertices where the cache does not pay (reads_cache() false: not recorded).
// In-scatter vertices follow their leaf's vertex policy (vertex_policy.hpp) when the cache's
// is enabled: its density, its control weight β, and plain vertices that read no more.
//
// Random numbers: three per direction, u ∈ [0, 1)³ (vertex_distribution::sample); the step
// estimator takes a fourth for its branch.
//
// A non-finite L passed to finish() is not recorded; it is counted through recorder.reject(),
// and finish() returns the sample's G (the estimate with a zero residual: finite, 0 for cv0).
// Hardening: a huge finite L whose estimate overflows saturates at ±(largest value) per
// channel; ω_o and the step's ray direction are normalised, zero or NaN ones become +z.
#pragma once

#include "smc/cache_query.hpp"
#include "smc/cache_record.hpp"
#include "smc/cell_centres.hpp"
#include "smc/phase.hpp"
#include "smc/radiance_cache.hpp"
#include "smc/recorder.hpp"
#include "smc/strategy.hpp"
#include "smc/vertex_distribution.hpp"

#include <algorithm>
#include <cassert>
#include <cstdint>
#include <optional>
#include <type_traits>
#include <utility>

namespace smc {

namespace detail {

template <typename Sample, typename = void>
struct has_policy_state : std::false_type {};
template <typename Sample>
struct has_policy_state<Sample, std::void_t<decltype(std::declval<const Sample&>().policy)>>
    : std::true_type {};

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

// The record of sample s (a vertex or step sample with a hint) for the traced L, whose estimate
// left `residual` (the leaf learns its mean square) and, for a vertex of a leaf with a policy,
// the policy's terms.
template <typename Sample, typename Spectrum>
cache_record<Spectrum> record_of(const Sample& s, const Spectrum& L, const Spectrum& residual) {
  cache_record<Spectrum> r{s.position, s.wi, L, s.hint, mean_square(residual)};
  if constexpr (has_policy_state<Sample>::value) {
    if (s.policy) {
      policy_sample t;
      if (policy_terms(Spectrum(scale(L, s.factor)), s.policy->G, s.policy->g, s.pdf,
                       s.policy->lobe_pdf, s.policy->mixture_pdf, s.policy->blend_pdf, t))
        r.policy = t;
    }
  }
  return r;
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
  // one L and learn from another. A non-finite L is rejected and counted. A sample that read
  // no leaf (begin_phase) is not recorded (a non-finite L is still counted).
  template <typename Sample, typename Recorder>
  void record(const Sample& s, const Spectrum& L, Recorder& rec) const {
    if (!is_finite(L)) return rec.reject();
    if constexpr (Strategy::uses_cache) {
      if (!s.hint) return;
      const Spectrum residual = static_cast<const Derived&>(*this).value(s, L) - s.G;
      rec.template record<Strategy::control_variate>(record_of(s, L, residual));
    }
  }
};

}  // namespace detail

// What a vertex's leaf policy learns from its sample (vertex_policy.hpp): G and g before the
// control weight β, and the candidate densities at ω_i.
template <typename Spectrum>
struct vertex_policy_state {
  Spectrum G, g;
  float mixture_pdf;  // the strategy's mixture
  float lobe_pdf;     // the lobe alone
  float blend_pdf;    // the blend's mixture (vertex_policy_config::blend)
};

// One vertex estimate's state after begin(): everything finish() needs.
template <typename Spectrum>
struct vertex_sample {
  glm::vec3 position;
  glm::vec3 wo;                               // toward the previous vertex
  glm::vec3 wi;                               // the direction to trace
  float pdf;                                  // p(ω_i) > 0
  float factor;                               // Φ(ω_o, ω_i): f = L·factor
  Spectrum G;                                 // ∫ g (times the policy's β)
  Spectrum g;                                 // g(ω_i) (times β)
  std::optional<record_hint<Spectrum>> hint;  // the leaf state read (none: no leaf read)
  std::optional<vertex_policy_state<Spectrum>> policy{};  // a leaf that learns its policy
  vertex_use use = vertex_use::cache;  // the leaf's choice that made it (vertex_policy.hpp)

  const glm::vec3& direction() const { return wi; }
  // false for a begin_phase() sample: no leaf read, nothing to record
  bool reads_cache() const { return hint.has_value(); }
  // false where f = 0 (below a surface): nothing to trace, the estimate is G - g/p
  bool traced() const { return factor > 0.0f; }
  // G + (f - g)/p for the traced L (a non-finite L: G). Affine in L: offset() + weight()·L, so
  // a wavefront renderer can accumulate it forward like emission and throughput
  // (docs/embedding.md).
  Spectrum value(const Spectrum& L) const {
    if (!is_finite(L)) return G;
    // a huge finite L can overflow float arithmetic: saturate rather than return Inf
    return finite_or(Spectrum(G + scale(L, factor / pdf) - scale(g, 1.0f / pdf)), G);
  }
  Spectrum offset() const { return G - scale(g, 1.0f / pdf); }
  float weight() const { return factor / pdf; }
};

// The sample of distribution d at x for its draw r (g and G with it).
template <typename Distribution>
auto sample_vertex(const glm::vec3& x, const Distribution& d,
                   const typename Distribution::sample_result& r) {
  using Spectrum = typename Distribution::spectrum;
  const leaf_view<Spectrum>& l = d.leaf();
  const Spectrum cached = d.cached_radiance_at(r.st);  // g̃(ω_i): the record's, and g's (cache)
  return vertex_sample<Spectrum>{x,
                                 d.wo(),
                                 r.direction,
                                 r.pdf,
                                 d.factor(r.direction),
                                 d.integral(),
                                 d.control(r, cached),
                                 record_hint<Spectrum>{l.node(), l.shape(), r.cell, cached}};
}
// The same for u (a vertex_distribution's draw).
template <typename Distribution>
auto sample_vertex(const glm::vec3& x, const Distribution& d, const glm::vec3& u) {
  return sample_vertex(x, d, d.sample(u));
}

// How a phase-aware estimator follows Φ (inscatter_estimator).
enum class phase_method { harmonic, product };

template <typename Strategy, typename Spectrum = glm::vec3>
class inscatter_estimator
    : public detail::recording_estimator<inscatter_estimator<Strategy, Spectrum>, Strategy,
                                         Spectrum> {
 public:
  using sample = vertex_sample<Spectrum>;
  template <typename Phase>
  using distribution_type = vertex_distribution<Strategy, Spectrum, Phase>;
  static constexpr cv_order order = Strategy::control_variate;

  // phase_aware (beyond the paper; docs/method.md, "Anisotropy"): a control variate and a
  // sampling density that follow Φ (vertex_distribution.hpp):
  //   harmonic (the default): O(1) per vertex, for a zonal lobe (moments()) in a cache that
  //     keeps its leaves' harmonics (radiance_cache_config::harmonics); elsewhere the product;
  //   product: the cell-constant g = c_k·Φ(ω_o, ω_k) and is1 sampling of q_k·Φ_k, O(N) per
  //     vertex; leaves of more than max_cv_cells cells (at most lobe_table::capacity) or of
  //     non-power-of-two shapes keep the cache form.
  // Off for is0_cv0 (no cache).
  explicit inscatter_estimator(cache_query<Spectrum> cache, float defensive = default_defensive,
                               bool phase_aware = false,
                               phase_method method = phase_method::harmonic,
                               std::uint32_t max_cv_cells = lobe_table::capacity)
      : cache_(cache),
        eps_(detail::clamp_defensive(defensive)),
        harmonic_(phase_aware && Strategy::uses_cache && method == phase_method::harmonic),
        centres_(phase_aware && Strategy::uses_cache
                     ? (max_cv_cells < lobe_table::capacity ? max_cv_cells : lobe_table::capacity)
                     : 0) {}
  float defensive() const { return eps_; }
  bool phase_aware() const { return centres_.find({1, 1}) != nullptr; }
  phase_method method() const { return harmonic_ ? phase_method::harmonic : phase_method::product; }
  // The cell centres of the product form (empty unless phase_aware()).
  const cell_centre_table& centres() const { return centres_; }
  // The vertex at x, ω_o (one leaf lookup): the cache form, or phase-aware the harmonic form
  // where it applies. The phase must outlive it.
  template <typename Phase>
  distribution_type<Phase> distribution(const glm::vec3& x, const glm::vec3& wo,
                                        const Phase& phase) const {
    return distribution_at(cache_.view(x), phase, wo);
  }
  // The same, phase-aware: the harmonic form where it applies, else the product form, for which
  // `table` receives Φ(ω_o, ·) at the leaf's cell centres (made empty, and the cache form used,
  // if not phase-aware or the shape is not tabulated). The table must outlive the distribution.
  template <typename Phase>
  distribution_type<Phase> distribution(const glm::vec3& x, const glm::vec3& wo, const Phase& phase,
                                        lobe_table& table) const {
    const leaf_view<Spectrum> l = cache_.view(x);
    return distribution_at(l, phase, safe_normalize(wo), table);
  }
  // The same two at a located leaf (ω_o unit where a table is given); the table is refilled
  // only if it holds another shape or ω_o.
  // Under the vertex policy, the leaf's choice: its control weight β, and the lobe alone for a
  // choice other than `cache`.
  template <typename Phase>
  distribution_type<Phase> distribution_at(const leaf_view<Spectrum>& l, const Phase& phase,
                                           const glm::vec3& wo) const {
    return follow_policy(l, distribution_type<Phase>(
                                l, phase, wo, eps_,
                                harmonic_ ? vertex_form::harmonic : vertex_form::cache, nullptr));
  }
  template <typename Phase>
  distribution_type<Phase> distribution_at(const leaf_view<Spectrum>& l, const Phase& phase,
                                           const glm::vec3& wo, lobe_table& table) const {
    if (uses_harmonics(l, phase))
      return follow_policy(
          l, distribution_type<Phase>(l, phase, wo, eps_, vertex_form::harmonic, nullptr));
    if (!table.fits(l.shape(), wo)) table.fill(centres_, l.shape(), phase, wo);
    return follow_policy(l, distribution_type<Phase>(l, phase, wo, eps_, &table));
  }
  // True where vertices follow their leaves' learned choices (vertex_policy.hpp): a strategy
  // with a cache whose policy is enabled.
  bool follows_policy() const { return Strategy::uses_cache && cache_.policy().enabled; }
  // True where the harmonic form applies: phase-aware harmonic, a zonal lobe, a leaf with
  // harmonics.
  template <typename Phase>
  bool uses_harmonics(const leaf_view<Spectrum>& l, const Phase&) const {
    return has_zonal_moments_v<Phase> && harmonic_ && l.harmonics() != nullptr;
  }
  template <typename Phase>
  distribution_type<Phase> distribution(const glm::vec3&, const glm::vec3&,
                                        const Phase&&) const = delete;  // dangles
  template <typename Phase>
  distribution_type<Phase> distribution(const glm::vec3&, const glm::vec3&, const Phase&&,
                                        lobe_table&) const = delete;  // dangles
  // Fig. 2, first half: locate the leaf, draw ω_i, read G and g(ω_i) from that one state.
  template <typename Phase>
  sample begin(const glm::vec3& x, const glm::vec3& wo, const Phase& phase,
               const glm::vec3& u) const {
    if constexpr (!Strategy::uses_cache) {
      return begin_phase(x, wo, phase, u);
    } else if (phase_aware()) {
      lobe_table table;
      return begin(x, distribution(x, wo, phase, table), u);
    } else {
      return begin(x, distribution(x, wo, phase), u);
    }
  }
  // Plain Monte Carlo at x, whatever the strategy: ω_i from the phase function alone, no
  // cache read (G = g = 0, value = L·Φ/p). Such a sample is not recorded: a renderer uses it
  // where the cache does not pay (docs/method.md, "Heterogeneous media").
  template <typename Phase>
  static sample begin_phase(const glm::vec3& x, const glm::vec3& wo, const Phase& phase,
                            const glm::vec3& u) {
    const glm::vec3 w = safe_normalize(wo);
    const phase_sample ps = phase.sample(w, {u.y, u.z});
    const Spectrum zero = spectrum_traits<Spectrum>::zero();
    return {x, w, ps.direction, ps.pdf, phase.eval(w, ps.direction), zero, zero, std::nullopt};
  }
  // The same from a distribution of the vertex at x (several draws share one lookup). Under
  // the vertex policy (the distribution already weighted by its leaf's β: distribution_at), in
  // a `plain` leaf all but a share `explore` of the vertices (u.x, which lobe sampling leaves
  // free) read nothing more and are not recorded; the estimate is f/p_lobe either way.
  template <typename Phase>
  sample begin(const glm::vec3& x, const distribution_type<Phase>& d, const glm::vec3& u) const {
    // a distribution the policy did not make (its own constructor) is the strategy's
    if (!follows_policy() || !d.use()) return sample_vertex(x, d, u);
    const vertex_use use = *d.use();
    const auto r = d.sample(u);
    const Spectrum zero = spectrum_traits<Spectrum>::zero();
    if (use == vertex_use::plain && !(u.x < cache_.policy().explore))
      return {x,    d.wo(), r.direction,  r.pdf,        d.factor(r.direction),
              zero, zero,   std::nullopt, std::nullopt, vertex_use::plain};
    const leaf_view<Spectrum>& l = d.leaf();
    const Spectrum cached = d.cached_radiance_at(r.st);
    const Spectrum g = d.unweighted_control(r, cached);
    const float beta = d.control_weight();
    // the candidates' densities at ω; the blend's is the sampled one in a blend leaf
    const float eps_b = blend_defensive(d);
    const float p_blend = eps_b == d.defensive() ? r.pdf : d.pdf_with(r, eps_b);
    return {x,
            d.wo(),
            r.direction,
            r.pdf,
            d.factor(r.direction),
            scale(d.unweighted_integral(), beta),
            scale(g, beta),
            record_hint<Spectrum>{l.node(), l.shape(), r.cell, cached},
            vertex_policy_state<Spectrum>{d.unweighted_integral(), g, d.strategy_pdf(r), r.lobe_pdf,
                                          p_blend},
            use};
  }

  // G + (f - g)/p with f = L·Φ for the traced L (finish = record + value).
  Spectrum value(const sample& s, const Spectrum& L) const { return s.value(L); }

  // Convenience: begin, trace(x, ω_i) → L, finish.
  template <typename Phase, typename Trace, typename Recorder>
  Spectrum estimate(const glm::vec3& x, const glm::vec3& wo, const Phase& phase, const glm::vec3& u,
                    Trace&& trace, Recorder& rec) const {
    const sample s = begin(x, wo, phase, u);
    return this->finish(s, trace(x, s.direction()), rec);
  }

 private:
  template <typename Distribution>
  Distribution follow_policy(const leaf_view<Spectrum>& l, Distribution d) const {
    if (!follows_policy()) return d;
    const vertex_choice& c = l.choice();
    if (!c.samples_cache())
      d.sample_lobe();
    else if (c.use == vertex_use::blend)
      d.sample_with(blend_defensive(d));
    d.weight_control(c.use == vertex_use::plain ? 0.0f : c.beta);
    d.set_use(c.use);
    return d;
  }

  // ε_b of the blend for a distribution: at least its strategy's ε
  template <typename Distribution>
  float blend_defensive(const Distribution& d) const {
    return std::max(d.strategy_defensive(), cache_.policy().blend);
  }

  cache_query<Spectrum> cache_;
  float eps_;
  bool harmonic_;              // phase-aware, harmonic method
  cell_centre_table centres_;  // empty unless phase-aware
};

// One ray-marching step's state after begin() (eq. 9).
template <typename Spectrum>
struct step_sample {
  bool scattered;      // true: Ω_s (trace ω_i); false: Ω_t (continue along the ray)
  glm::vec3 position;  // where the step's scattering is evaluated
  glm::vec3 wi;        // the direction to trace: ω_i, or the ray's own direction
  float pdf;           // P(Ω_t), or the joint density of Ω_s at ω_i
  float factor;        // Φ(ω_o, ω_i) (scattered only)
  float k_t, k_s;
  Spectrum G;                                 // k_t·g̃(ω_ray) + k_s·mean
  std::optional<record_hint<Spectrum>> hint;  // the leaf state (its g̃ at the traced direction)
  const glm::vec3& direction() const { return wi; }
  // The factor f/p applies to the traced L: k_s·Φ/p or k_t/P(Ω_t).
  float weight() const { return (scattered ? k_s * factor : k_t) / pdf; }
};

template <typename Strategy, typename Spectrum = glm::vec3>
class step_estimator
    : public detail::recording_estimator<step_estimator<Strategy, Spectrum>, Strategy, Spectrum> {
 public:
  using sample = step_sample<Spectrum>;
  static constexpr cv_order order = Strategy::control_variate;

  explicit step_estimator(cache_query<Spectrum> cache, float defensive = default_defensive)
      : cache_(cache), eps_(detail::clamp_defensive(defensive)) {}

  // One step at x of a ray travelling along `dir` (unit). u.x picks the branch, (u.y, u.z, u.w)
  // are the direction's three numbers (vertex_distribution::sample).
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
      if (u.x < pt_analog) return {false, x, dir, pt_analog, 0.0f, k_t, k_s, zero, std::nullopt};
      const phase_sample ps = phase.sample(wo, {u.z, u.w});
      return {
          true, x,    ps.direction, (1.0f - pt_analog) * ps.pdf, phase.eval(wo, ps.direction), k_t,
          k_s,  zero, std::nullopt};
    } else {
      const vertex_distribution<Strategy, Spectrum, Phase> v(cache_.view(x), phase, wo, eps_);
      const leaf_view<Spectrum>& c = v.leaf();
      const glm::vec2 st_ray = direction_to_st(dir);
      const std::uint32_t cell_ray = cell_of(st_ray, c.shape());
      const Spectrum g_ray = v.cached_radiance_at(st_ray);
      const Spectrum G = scale(g_ray, k_t) + scale(v.integral(), k_s);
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
        return {false, x,    dir,
                pt,    0.0f, k_t,
                k_s,   G,    record_hint<Spectrum>{c.node(), c.shape(), cell_ray, g_ray}};
      // Ω_s: the joint density is (1 - P_t)·p(ω) with p the mixture whose cache weight is
      // (1-ε)(1-P_t^cache) / (1 - P_t): sampled as that two-component mixture
      const float w_cache = (1.0f - eps) * (1.0f - pt_cache), w_phase = eps * (1.0f - pt_analog);
      const float e = w_cache + w_phase > 0.0f ? w_phase / (w_cache + w_phase) : 1.0f;
      const vertex_distribution<Strategy, Spectrum, Phase> vs(c, phase, wo, e);
      const auto d = vs.sample(ud);
      return {true,
              x,
              d.direction,
              (1.0f - pt) * d.pdf,
              phase.eval(wo, d.direction),
              k_t,
              k_s,
              G,
              record_hint<Spectrum>{c.node(), c.shape(), d.cell, vs.cached_radiance_at(d.st)}};
    }
  }

  // G + (f - g)/p over the virtual domain (finish = record + value, from the base).
  Spectrum value(const sample& s, const Spectrum& L) const {
    if (!is_finite(L)) return s.G;
    const Spectrum g = s.hint ? s.hint->cached_radiance : spectrum_traits<Spectrum>::zero();
    const Spectrum v =
        s.G + (s.scattered
                   ? scale(Spectrum(scale(L, s.factor) - scale(g, inv_four_pi)), s.k_s / s.pdf)
                   : scale(Spectrum(L - g), s.k_t / s.pdf));
    return finite_or(v, s.G);
  }

  template <typename Phase, typename Trace, typename Recorder>
  Spectrum estimate(const glm::vec3& x, const glm::vec3& dir, float k_t, float k_s,
                    const Phase& phase, const glm::vec4& u, Trace&& trace, Recorder& rec) const {
    const sample s = begin(x, dir, k_t, k_s, phase, u);
    return this->finish(s, trace(x, s), rec);
  }

 private:
  cache_query<Spectrum> cache_;
  float eps_;
};

}  // namespace smc
