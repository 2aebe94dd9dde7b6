// The ray control variate (method.md, "The ray control variate"): the cache on a whole ray segment,
// not only at its scattering points, as a two-phase estimator like the others.
//
// A segment o + t·d, t ∈ [t_0, t_n], is given by the renderer as homogeneous pieces
// [t_{i-1}, t_i) with σ_t,i and albedo α_i (one piece for a homogeneous medium; voxel runs or
// majorant segments for a heterogeneous one). With τ the optical depth from t_0, T = e^{-τ_n}
// and the measure α e^{-τ} dτ of total W = Σ_i α_i (e^{-τ_{i-1}} - e^{-τ_i}), whose CDF is u:
//   L = T·L_behind + ∫ σ_s e^{-τ} L_i dt = T·L_behind + W ∫_0^1 L_i(x(u)) du.
// With a control variate G'(u) whose integral is exact, and n continuations (E[n] = s):
//   L̂ = T·L_behind + W·∫_0^1 G' du + (W/s) Σ_{j<n} (L̂_i(x(u_j)) - G'(u_j)),
//   n = ⌊s⌋ + [ξ < s - ⌊s⌋]  (Russian roulette for s < 1, splitting above),
//   u_j = (j + ξ')/n         (stratified forced-scattering points along the segment),
// each L̂_i an in-scatter SMC estimate at x(u_j) (estimator.hpp) from one vertex_distribution.
// Unbiased for any s > 0 chosen before the traces (the SplittingPolicy; splitting.hpp learns it
// from the cache) and any G' fixed before them.
//
// G' (ray_cv_config::g_prime):
//   knots (default): linear in u through the leaf means at u_k = (k + ½)/K and constant beyond
//     the outer knots; ∫_0^1 G' du is exactly the mean of the K knot values. Costs K point
//     lookups, and is continuous along the ray (docs/method.md, "The ray control variate").
//   octree: the mean of the octree node containing x(t) at `level` (the leaf if shallower),
//     0 outside the cache's bounds; its integral sums the nodes the segment crosses.
// begin() takes the roulette decision before any in-scatter query, so a killed segment costs
// only its control variate.
#pragma once

#include "smc/estimator.hpp"
#include "smc/math.hpp"
#include "smc/splitting.hpp"

#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>

namespace smc {

// One homogeneous piece of a segment, ending at t_end (it starts where the previous ended).
struct medium_piece {
  float t_end;
  float sigma_t;  // ≥ 0
  float albedo;   // in [0, 1]
};

struct ray_cv_config {
  enum class g_prime_kind { knots, octree };
  g_prime_kind g_prime = g_prime_kind::knots;
  std::uint32_t knots = 4;                  // K, 1 … max_knots
  std::uint32_t level = ~std::uint32_t(0);  // the octree level G' reads (default: the leaves)
  float defensive = default_defensive;      // ε of the in-scatter estimates (is1)
  bool phase_aware = false;  // their phase-aware control variate (inscatter_estimator)
  // and its method (harmonic where the cache keeps harmonics and the phase is zonal)
  phase_method method = phase_method::harmonic;
};

// What begin() knew about a segment: its weights, its control variate and the continuations
// it decided on (positions and G' at each).
template <typename Spectrum>
struct ray_segment {
  static constexpr std::uint32_t max_knots = 8;
  static constexpr std::uint32_t max_continuations = 8;

  glm::vec3 direction{0.0f, 0.0f, 1.0f};  // the ray's (unit); ω_o = -direction at every x_j
  float transmittance = 1.0f;             // T: the weight of the radiance behind the segment
  float scattering_weight = 0.0f;         // W = ∫ α e^{-τ} dτ: the in-scattering's
  Spectrum g_prime_integral = spectrum_traits<Spectrum>::zero();  // W·∫_0^1 G' du, exact
  float predicted_m2 = 0.0f;        // mean of the leaves' learned residual moment along the segment
  std::uint32_t young = 0;          // residual count of the least-informed of those leaves
  float splitting = 0.0f;           // s, clamped into [0, max_continuations]
  std::uint32_t continuations = 0;  // n
  std::uint32_t knots = 0;
  // entries [0, knots) and [0, continuations) are set
  Spectrum knot[max_knots];
  glm::vec3 position[max_continuations];  // x(u_j)
  std::uint32_t leaf[max_continuations];  // the leaf containing x(u_j)
  float distance[max_continuations];      // t(u_j): the forced-scattering distances
  Spectrum g_prime[max_continuations];    // G'(u_j)

  // The segment's estimate without its continuations: T·L_behind + W·∫G'.
  Spectrum base(const Spectrum& behind) const {
    return scale(behind, transmittance) + g_prime_integral;
  }
  // The factor W/s of each continuation's residual.
  float continuation_weight() const {
    return splitting > 0.0f ? scattering_weight / splitting : 0.0f;
  }
};

// One continuation: the in-scatter sample at x_j and what to subtract from its estimate.
template <typename Spectrum>
struct ray_continuation {
  vertex_sample<Spectrum> scatter;
  Spectrum g_prime;           // G'(u_j)
  float continuation_weight;  // W/s
  const glm::vec3& position() const { return scatter.position; }
  const glm::vec3& direction() const { return scatter.wi; }
  // finish() is affine in L: (W/s)·(L̂_i - G') = offset() + weight()·L.
  Spectrum offset() const {
    return scale(Spectrum(scatter.offset() - g_prime), continuation_weight);
  }
  float weight() const { return continuation_weight * scatter.weight(); }
};

template <typename Strategy, typename Spectrum = glm::vec3>
class ray_estimator {
 public:
  using segment = ray_segment<Spectrum>;
  using continuation = ray_continuation<Spectrum>;
  template <typename Phase>
  using distribution_type = vertex_distribution<Strategy, Spectrum, Phase>;
  static constexpr bool uses_cv = Strategy::control_variate != cv_order::none;

  ray_estimator(cache_query<Spectrum> cache, const ray_cv_config& config = {})
      : cache_(cache),
        config_(config),
        inscatter_(cache, config.defensive, config.phase_aware, config.method) {
    config_.knots = config.knots < 1
                        ? 1
                        : (config.knots > segment::max_knots ? segment::max_knots : config.knots);
  }

  const ray_cv_config& config() const { return config_; }
  const inscatter_estimator<Strategy, Spectrum>& inscatter() const { return inscatter_; }

  // Phase 1 for the segment o + t·d, t from t0 through the pieces: T, W, the control variate
  // and its exact integral, then s = policy(segment) and the continuations' forced points.
  // u.x decides the roulette / splitting count, u.y the stratified positions. d is unit.
  // With config.phase_aware, a knot's value is the phase-weighted leaf integral
  // (4π/N)·Σ_k c_k·Φ(-d, ω_k) instead of the leaf mean (ω_o = -d at every point of the ray),
  // and `table` (the caller's scratch, for the continuations' distributions too) receives Φ at
  // the cell centres of the first tabulated leaf's shape.
  template <typename Policy, typename Phase = isotropic_phase>
  segment begin(const glm::vec3& o, const glm::vec3& d, float t0, const medium_piece* pieces,
                std::uint32_t count, Policy&& policy, const glm::vec2& u,
                const Phase& phase = Phase{}, lobe_table* table = nullptr) const {
    segment seg;
    seg.direction = d;
    // T and W = Σ α_i (E_{i-1} - E_i), E = e^{-τ}
    float E = 1.0f, t_prev = t0;
    for (std::uint32_t i = 0; i < count; ++i) {
      const medium_piece& p = pieces[i];
      assert(p.t_end >= t_prev && p.sigma_t >= 0.0f && p.albedo >= 0.0f && p.albedo <= 1.0f);
      const float E_next = E * std::exp(-p.sigma_t * length(p, t_prev));
      seg.scattering_weight += p.albedo * (E - E_next);
      E = E_next;
      t_prev = p.t_end;
    }
    seg.transmittance = E;
    if (!(seg.scattering_weight > 0.0f)) return seg;  // nothing scatters: T·L_behind exactly
    const auto& snap = cache_.snapshot();
    // G' and its integral
    if constexpr (uses_cv) {
      if (config_.g_prime == ray_cv_config::g_prime_kind::knots) {
        seg.knots = config_.knots;
        Spectrum sum = spectrum_traits<Spectrum>::zero();
        bool filled = false;
        std::uint32_t last_node = ~std::uint32_t(0);  // knots in one leaf share its value
        // harmonic: a_1·Y_1m(axis) (the phase's axis at ω_o = -d), the nodes' dipoles' weights
        const bool dipole_knots = harmonic_knots<Phase>();
        float a1y[3] = {0.0f, 0.0f, 0.0f};
        if constexpr (has_zonal_moments_v<Phase>) {
          if (dipole_knots) {
            const zonal_moments zm = phase.moments(-d);
            float y[sh_terms];
            sh_basis(zm.axis, y);
            for (int m = 0; m < 3; ++m) a1y[m] = zm.a[1] * y[1 + m];
          }
        }
        float m2 = 0.0f;
        seg.young = ~std::uint32_t(0);
        piece_walk walk(pieces, count, t0, seg.scattering_weight, seg.transmittance);
        for (std::uint32_t k = 0; k < seg.knots; ++k) {
          const float tk = walk.at((float(k) + 0.5f) / float(seg.knots));
          const std::uint32_t node = snap.locate(o + tk * d, config_.level);
          const auto& info = snap.summary(node);
          seg.knot[k] = info.mean;
          if (dipole_knots) {
            // harmonic: the degree-1 Funk-Hecke integral of the node (its summary alone)
            const Spectrum* dip = snap.dipole(node);
            seg.knot[k] =
                info.mean + scale(dip[0], a1y[0]) + scale(dip[1], a1y[1]) + scale(dip[2], a1y[2]);
          } else if (config_.phase_aware && snap.is_leaf(node)) {
            if (node == last_node) {
              seg.knot[k] = seg.knot[k - 1];
            } else {
              const leaf_view<Spectrum> l = snap.view(node);
              if (!filled && table) table->fill(inscatter_.centres(), l.shape(), phase, -d);
              filled = true;
              if (const glm::vec3* c = inscatter_.centres().find(l.shape())) {
                seg.knot[k] = table && table->fits(l.shape())
                                  ? cell_constant_integral(
                                        l, [&](std::uint32_t i) { return table->value[i]; })
                                  : cell_constant_integral(
                                        l, [&](std::uint32_t i) { return phase.eval(-d, c[i]); });
              }
            }
            last_node = node;
          }
          sum = sum + seg.knot[k];
          m2 += info.residual_m2;
          seg.young = info.residual_count < seg.young ? info.residual_count : seg.young;
        }
        seg.g_prime_integral = scale(sum, seg.scattering_weight / float(seg.knots));
        seg.predicted_m2 = m2 / float(seg.knots);
      } else {
        octree_control(o, d, t0, pieces, count, seg);
      }
    } else {
      // cv0: no control variate; the leaves' residual moments still guide the policy
      piece_walk walk(pieces, count, t0, seg.scattering_weight, seg.transmittance);
      const std::uint32_t node = snap.locate(o + walk.at(0.5f) * d);
      const auto& info = snap.summary(node);
      seg.predicted_m2 = info.residual_m2;
      seg.young = info.residual_count;
      // phase-aware is1_cv0: Φ at the middle leaf's cell centres, for the continuations'
      // product sampling (vertex_distribution)
      if (config_.phase_aware && table && snap.is_leaf(node) && !harmonic_knots<Phase>())
        table->fill(inscatter_.centres(), snap.view(node).shape(), phase, -d);
    }
    // the continuations: s from the policy, then n and the stratified forced points
    // (an s ≤ 0 or NaN would drop the residual, a bias: such a policy falls back to s = W)
    float s = float(policy(static_cast<const segment&>(seg)));
    assert(s > 0.0f);
    if (!(s > 0.0f)) s = seg.scattering_weight;
    const float s_max = float(segment::max_continuations);
    seg.splitting = s > 0.0f ? (s < s_max ? s : s_max) : 0.0f;
    const auto whole = std::uint32_t(seg.splitting);
    seg.continuations = whole + std::uint32_t(u.x < seg.splitting - float(whole));
    if (seg.continuations > segment::max_continuations)
      seg.continuations = segment::max_continuations;
    piece_walk walk(pieces, count, t0, seg.scattering_weight, seg.transmittance);
    for (std::uint32_t j = 0; j < seg.continuations; ++j) {
      const float uj = (float(j) + u.y) / float(seg.continuations);
      seg.distance[j] = walk.at(uj);
      seg.position[j] = o + seg.distance[j] * d;
      cache_.count_if_outside(seg.position[j]);  // an in-scatter query there (knots are not)
      seg.leaf[j] = snap.locate(seg.position[j]);
      prefetch(&snap.header(seg.leaf[j]));  // scatter() reads it next
      seg.g_prime[j] = g_prime_at(seg, uj, seg.position[j], snap);
    }
    return seg;
  }

  // A homogeneous segment [t0, t1].
  template <typename Policy, typename Phase = isotropic_phase>
  segment begin(const glm::vec3& o, const glm::vec3& d, float t0, float t1, float sigma_t,
                float albedo, Policy&& policy, const glm::vec2& u, const Phase& phase = Phase{},
                lobe_table* table = nullptr) const {
    const medium_piece piece{t1, sigma_t, albedo};
    return begin(o, d, t0, &piece, 1, std::forward<Policy>(policy), u, phase, table);
  }

  // Phase 2, per continuation j < seg.continuations: the in-scatter sample at x_j (u: the
  // direction's three numbers, vertex_distribution::sample). `table`: begin()'s.
  template <typename Phase>
  continuation scatter(const segment& seg, std::uint32_t j, const Phase& phase, const glm::vec3& u,
                       lobe_table* table = nullptr) const {
    assert(j < seg.continuations);
    if constexpr (!Strategy::uses_cache) {
      (void)table;
      return {inscatter_.begin(seg.position[j], -seg.direction, phase, u), seg.g_prime[j],
              seg.continuation_weight()};
    } else {
      return scatter(seg, j, distribution(seg, j, phase, table), u);
    }
  }
  // The same in two steps (strategies with a cache): the vertex at x_j, located once, whose
  // pdf(ω) a renderer can also weight a light sample with (MIS), then the sample from it.
  // Phase-aware: the product form from `table`, refilled if it holds another shape or ω_o.
  template <typename Phase>
  distribution_type<Phase> distribution(const segment& seg, std::uint32_t j, const Phase& phase,
                                        lobe_table* table = nullptr) const {
    assert(j < seg.continuations);
    // immediate learning may have refined the leaf since begin(): then locate again
    const auto& snap = cache_.snapshot();
    const std::uint32_t n = snap.is_leaf(seg.leaf[j]) ? seg.leaf[j] : snap.locate(seg.position[j]);
    const leaf_view<Spectrum> l = snap.view(n);
    const glm::vec3 wo = -seg.direction;
    if (inscatter_.phase_aware() && table) return inscatter_.distribution_at(l, phase, wo, *table);
    return inscatter_.distribution_at(l, phase, wo);
  }
  template <typename Phase>
  distribution_type<Phase> distribution(const segment&, std::uint32_t, const Phase&&,
                                        lobe_table* = nullptr) const = delete;  // dangles
  template <typename Phase>
  continuation scatter(const segment& seg, std::uint32_t j, const distribution_type<Phase>& d,
                       const glm::vec3& u) const {
    return {inscatter_.begin(seg.position[j], d, u), seg.g_prime[j], seg.continuation_weight()};
  }

  // Continuation j's share of the segment's estimate for the traced L, (W/s)(L̂_i - G'), and
  // its record (L at x_j, ω_i; the leaf learns the squared residual (L̂_i - G')²).
  // A non-finite L is rejected, counted, and contributes a zero residual.
  template <typename Recorder>
  Spectrum finish(const continuation& c, const Spectrum& L, Recorder& rec) const {
    if (!is_finite(L)) {
      rec.reject();
      return spectrum_traits<Spectrum>::zero();
    }
    const Spectrum residual = c.scatter.value(L) - c.g_prime;
    if constexpr (Strategy::uses_cache)
      if (c.scatter.hint)
        rec.template record<Strategy::control_variate>(detail::record_of(c.scatter, L, residual));
    return scale(residual, c.continuation_weight);
  }

 private:
  // True where knots read the nodes' dipoles: phase-aware by the harmonic method, a zonal
  // phase, a cache keeping harmonics.
  template <typename Phase>
  bool harmonic_knots() const {
    return has_zonal_moments_v<Phase> && inscatter_.method() == phase_method::harmonic &&
           cache_.snapshot().harmonics();
  }
  static void prefetch(const void* p) {
#if defined(__GNUC__) || defined(__clang__)
    __builtin_prefetch(p);
    __builtin_prefetch(static_cast<const char*>(p) + 64);
#else
    (void)p;
#endif
  }

  static float length(const medium_piece& p, float t_start) {
    return p.t_end > t_start ? p.t_end - t_start : 0.0f;
  }

  // Walks the pieces forward: t(u) at non-decreasing CDF values u of the measure α e^{-τ} dτ
  // (total W > 0). One exp per piece entered; for a single piece none (its end's E is T).
  class piece_walk {
   public:
    piece_walk(const medium_piece* pieces, std::uint32_t count, float t0, float W, float T)
        : cur_(pieces), last_(pieces + (count - 1)), t_start_(t0), W_(W) {
      enter(count == 1 ? T : std::exp(-pieces->sigma_t * length(*pieces, t0)));
    }
    float at(float u) {
      const float m = u * W_;  // the mass to cover from t_0
      while (!(m < covered_ + mass_) && cur_ != last_) {
        covered_ += mass_;
        t_start_ = cur_->t_end;
        E_ = E_end_;
        ++cur_;
        enter(E_ * std::exp(-cur_->sigma_t * length(*cur_, t_start_)));
      }
      if (!(mass_ > 0.0f) || !(cur_->sigma_t > 0.0f)) return t_start_;
      // within the piece: e^{-σ(t - t_start)} = 1 - (m - covered)/(α E)
      float f = over(m - covered_, alpha_E_, inv_alpha_E_);
      f = f > 0.0f ? (f < 1.0f ? f : 1.0f) : 0.0f;
      const float dt = over(-log1p_fast(-f), cur_->sigma_t, inv_sigma_);
      return t_start_ + (dt < len_ ? dt : len_);
    }

   private:
    // a piece's constants, once per piece entered: at() then divides nothing but in log1p,
    // except by a subnormal αE or σ, whose reciprocal would overflow
    void enter(float E_end) {
      E_end_ = E_end;
      mass_ = cur_->albedo * (E_ - E_end_);
      alpha_E_ = cur_->albedo * E_;
      inv_alpha_E_ = reciprocal(alpha_E_);
      inv_sigma_ = reciprocal(cur_->sigma_t);
      len_ = length(*cur_, t_start_);
    }
    static float reciprocal(float x) {
      return x >= std::numeric_limits<float>::min() ? 1.0f / x : 0.0f;
    }
    static float over(float a, float b, float inv_b) { return inv_b > 0.0f ? a * inv_b : a / b; }
    const medium_piece* cur_;
    const medium_piece* last_;
    float t_start_, W_, E_ = 1.0f, E_end_ = 1.0f, mass_ = 0.0f, covered_ = 0.0f;
    float alpha_E_ = 0.0f, inv_alpha_E_ = 0.0f, inv_sigma_ = 0.0f, len_ = 0.0f;
  };

  // G'(u) of the segment's control variate, at x = x(u).
  Spectrum g_prime_at(const segment& seg, float u, const glm::vec3& x,
                      const cache_snapshot<Spectrum>& snap) const {
    if constexpr (!uses_cv) {
      return spectrum_traits<Spectrum>::zero();
    } else if (config_.g_prime == ray_cv_config::g_prime_kind::knots) {
      const float p = u * float(seg.knots) - 0.5f;  // knot k at p = k
      if (!(p > 0.0f)) return seg.knot[0];
      if (!(p < float(seg.knots - 1))) return seg.knot[seg.knots - 1];
      const auto k = std::uint32_t(p);
      const float f = p - float(k);
      return scale(seg.knot[k], 1.0f - f) + scale(seg.knot[k + 1], f);
    } else {
      if (!snap.bounds().contains(x)) return spectrum_traits<Spectrum>::zero();
      return snap.mean(snap.locate(x, config_.level));
    }
  }

  // G' = the mean of the node at config_.level containing x(t), 0 outside the bounds:
  // ∫ α e^{-τ} G' dτ over the nodes each piece crosses.
  void octree_control(const glm::vec3& o, const glm::vec3& d, float t0, const medium_piece* pieces,
                      std::uint32_t count, segment& seg) const {
    const auto& snap = cache_.snapshot();
    Spectrum sum = spectrum_traits<Spectrum>::zero();
    double m2 = 0.0, mass_sum = 0.0;
    seg.young = ~std::uint32_t(0);
    float E = 1.0f, t_prev = t0;
    for (std::uint32_t i = 0; i < count; ++i) {
      const medium_piece& p = pieces[i];
      if (p.albedo > 0.0f && p.t_end > t_prev) {
        const float E_in = E, sigma = p.sigma_t, alpha = p.albedo, start = t_prev;
        float e_in = -1.0f;  // e^{-σ(t_in - start)}, carried from one node to the next
        cache_.for_each_node_along(
            o, d, t_prev, p.t_end, config_.level, [&](float a, float b, std::uint32_t node) {
              // the first node may start inside the piece (the octree's bounds clip it)
              if (e_in < 0.0f) e_in = std::exp(-sigma * (a - start));
              const float e_out = std::exp(-sigma * (b - start));
              const float mass = alpha * E_in * (e_in - e_out);
              sum = sum + scale(snap.mean(node), mass);
              const auto& info = snap.summary(node);
              m2 += double(mass) * double(info.residual_m2);
              mass_sum += double(mass);
              seg.young = info.residual_count < seg.young ? info.residual_count : seg.young;
              e_in = e_out;
            });
      }
      E *= std::exp(-p.sigma_t * length(p, t_prev));
      t_prev = p.t_end;
    }
    seg.g_prime_integral = sum;
    seg.predicted_m2 = mass_sum > 0.0 ? float(m2 / mass_sum) : 0.0f;
    if (seg.young == ~std::uint32_t(0)) seg.young = 0;
  }

  cache_query<Spectrum> cache_;
  ray_cv_config config_;
  inscatter_estimator<Strategy, Spectrum> inscatter_;
};

}  // namespace smc
