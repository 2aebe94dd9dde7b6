// The vertex policy (beyond the paper; docs/method.md, "The vertex policy"): each leaf learns,
// from its own in-scatter estimates, how its vertices should use it, and the snapshot freezes
// that choice for a stage, so every estimate's rule is fixed before its trace (unbiased).
//
// A vertex's estimate with control weight β and sampling density p is
//   Y = β·G + (f - β·g)/p,
// unbiased for any β and any p > 0 where f ≠ 0. Centred on the leaf's own G (per channel),
// its second moment under a density p_s is quadratic in β:
//   E_s[(Y - G)²] = a_s + 2β·b_s + β²·c_s,  with x = f/p_s - G and h = G - g/p_s:
//   a_s = E_s[x²],  b_s = E_s[x·h],  c_s = E_s[h²],
// which is the variance plus E[(μ - G)²], the same for every choice (μ the exact value: every
// choice is unbiased). One leaf estimates all three for each candidate density (s = 0: the
// lobe alone, s = 1: the strategy's mixture (1 - ε)·p_cache + ε·p_lobe, s = 2: the same with
// the larger ε_b = `blend`) from the samples it actually draws, by importance reweighting with
// p_s/p (bounded by 1/ε for the lobe). The choice minimises that moment, with β* = -b_s/c_s
// clamped into [0, 1]; the mixture weight is thereby learned among ε, ε_b and 1:
//   cache:          the strategy's density, β*;
//   blend:          the mixture with ε_b, β*;
//   lobe_sampling:  the lobe's density (is0), β*;
//   plain:          the lobe's density, β = 0, and only a share `explore` of the vertices reads
//                   the leaf and records (the rest cost what plain MC costs).
// A leaf that has seen fewer than min_count estimates keeps the choice it has (a fresh cache's
// is the strategy's own: cache, β = 1; a split leaf's children inherit their parent's); a
// switch needs `hysteresis` more efficiency than staying.
#pragma once

#include "smc/spectrum.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace smc {

// (blend last: the values of the earlier uses are stored in saved caches)
enum class vertex_use : std::uint8_t { cache, lobe_sampling, plain, blend };

inline const char* vertex_use_name(vertex_use u) {
  return u == vertex_use::cache   ? "cache"
         : u == vertex_use::plain ? "plain"
         : u == vertex_use::blend ? "blend"
                                  : "lobe-sampling";
}

// The candidate densities (policy_sample's first index).
enum policy_density : int { density_lobe, density_mixture, density_blend, policy_densities };

// What one leaf's vertices do in a stage.
struct vertex_choice {
  vertex_use use = vertex_use::cache;
  float beta = 1.0f;  // the control variate's coefficient β ∈ [0, 1]
  // true: a mixture with the cache (ε or ε_b); false: the lobe alone
  bool samples_cache() const { return use == vertex_use::cache || use == vertex_use::blend; }
  int density() const {
    return use == vertex_use::cache   ? density_mixture
           : use == vertex_use::blend ? density_blend
                                      : density_lobe;
  }
};

struct vertex_policy_config {
  bool enabled = true;            // false: every vertex is the strategy's (cache, β = 1)
  std::uint32_t min_count = 128;  // estimates a leaf needs before it chooses
  // the means are running means over the last ~window estimates (moving averages beyond): the
  // cache they were drawn from keeps learning, so old estimates describe an older cache
  std::uint32_t window = 1024;
  // a switch needs a (1 + hysteresis) times lower moment than staying (docs/results.md, "Safe
  // by default": 0.1 and 0.5 lost 3-10 % per sample on two scenes of small lights)
  float hysteresis = 1.0f;
  float explore = 0.25f;      // the share of a plain leaf's vertices that read it and record
  bool learn_beta = true;     // false: β stays 1 (the choice is among the uses only)
  bool lobe_sampling = true;  // the uses it may choose besides `cache`
  bool plain = true;
  // ε_b of the `blend` use's mixture (at least the strategy's ε); 0: no blend
  float blend = 0.5f;

  void validate() const {
    std::ostringstream err;
    if (!(hysteresis >= 0.0f) || !std::isfinite(hysteresis))
      err << "hysteresis must be finite and >= 0; ";
    if (!(explore > 0.0f && explore <= 1.0f)) err << "explore must be in (0, 1]; ";
    if (window < 1 || window > (1u << 30)) err << "window must be in [1, 2^30]; ";
    if (!(blend >= 0.0f && blend < 1.0f)) err << "blend must be in [0, 1); ";
    const std::string msg = err.str();
    if (!msg.empty()) throw std::invalid_argument("smc::vertex_policy_config: " + msg);
  }
};

// One estimate's terms: for each candidate density s (policy_density), the reweighted
// (a_s, b_s, c_s) of its sample, means over channels. NaN a_0: none (a record without terms).
struct policy_sample {
  float term[policy_densities][3];
  bool valid() const { return term[0][0] == term[0][0]; }
};

// The terms of one vertex estimate. f = Φ·L, G and g unscaled by β, p the density it was
// drawn with, p_lobe, p_mix and p_blend the candidates' densities at its direction. A
// non-finite term returns false (nothing to learn from).
template <typename Spectrum>
bool policy_terms(const Spectrum& f, const Spectrum& G, const Spectrum& g, float p, float p_lobe,
                  float p_mix, float p_blend, policy_sample& out) {
  using traits = spectrum_traits<Spectrum>;
  constexpr int n = channels_of<Spectrum>;
  const double dens[policy_densities] = {double(p_lobe), double(p_mix), double(p_blend)};
  const double inv_p = p > 0.0f ? 1.0 / double(p) : 0.0;
  bool finite = true;
  for (int s = 0; s < policy_densities; ++s) {
    const double ps = dens[s];
    double a = 0.0, b = 0.0, cc = 0.0;
    if (ps > 0.0 && p > 0.0f) {
      // one division per density (double: f/ps and its square overflow float for tiny ps)
      const double w = ps * inv_p, inv_ps = 1.0 / ps;
      for (int c = 0; c < n; ++c) {
        const double Gc = double(traits::get(G, c));
        const double x = double(traits::get(f, c)) * inv_ps - Gc;
        const double h = Gc - double(traits::get(g, c)) * inv_ps;
        a += x * x;
        b += x * h;
        cc += h * h;
      }
      a *= w / n;
      b *= w / n;
      cc *= w / n;
    }
    out.term[s][0] = float(a);
    out.term[s][1] = float(b);
    out.term[s][2] = float(cc);
    finite =
        finite && std::isfinite(float(a)) && std::isfinite(float(b)) && std::isfinite(float(cc));
  }
  return finite;
}

// A leaf's running means of policy_sample (over a learning window) and the choice they give.
class policy_moments {
 public:
  std::uint32_t count() const { return count_; }
  // Adds one sample (window: the records after which the means become moving averages).
  // A sample with a non-finite term, or one that would make a mean non-finite, is ignored.
  void add(const policy_sample& s, std::uint32_t window) {
    const std::uint32_t n = count_ < window ? count_ : window;
    const float k = 1.0f / (float(n) + 1.0f);
    float next[policy_densities][3];
    for (int i = 0; i < policy_densities; ++i)
      for (int j = 0; j < 3; ++j) {
        next[i][j] = m_[i][j] + (s.term[i][j] - m_[i][j]) * k;
        if (!std::isfinite(next[i][j])) return;
      }
    for (int i = 0; i < policy_densities; ++i)
      for (int j = 0; j < 3; ++j) m_[i][j] = next[i][j];
    if (count_ != std::numeric_limits<std::uint32_t>::max()) ++count_;
  }
  // The running mean of term j (0: a, 1: b, 2: c) of density s.
  float mean(int s, int j) const { return m_[s][j]; }
  // Stored means (a saved cache): false, and unchanged, unless they are finite with a, c ≥ 0.
  bool assign(const float m[policy_densities][3], std::uint32_t count) {
    for (int s = 0; s < policy_densities; ++s) {
      if (!(m[s][0] >= 0.0f) || !(m[s][2] >= 0.0f)) return false;
      for (int j = 0; j < 3; ++j)
        if (!std::isfinite(m[s][j])) return false;
    }
    for (int s = 0; s < policy_densities; ++s)
      for (int j = 0; j < 3; ++j) m_[s][j] = m[s][j];
    count_ = count;
    return true;
  }
  // Old estimates keep weight 1/d (a split: the children start from their parent's means).
  void divide_count(std::uint32_t d) { count_ /= d > 0 ? d : 1; }

  // The second moment about G under density s (policy_density) at control weight β.
  double second_moment(int s, double beta) const {
    return double(m_[s][0]) + 2.0 * beta * double(m_[s][1]) + beta * beta * double(m_[s][2]);
  }
  // β* = -b_s/c_s in [0, 1] (1 while c_s is 0).
  double best_beta(int s) const {
    const double c = double(m_[s][2]), b = double(m_[s][1]);
    if (!(c > 0.0)) return 1.0;
    const double beta = -b / c;
    return beta > 0.0 ? (beta < 1.0 ? beta : 1.0) : 0.0;
  }
  // The second moment about G of a choice (its variance + the common E[(μ - G)²]).
  double moment(const vertex_choice& c) const {
    const double m = second_moment(c.density(), c.use == vertex_use::plain ? 0.0 : double(c.beta));
    return m > 0.0 ? m : 0.0;  // rounding can put it below 0
  }
  // A choice these settings allow (a stored one: the uses switched off become the cache,
  // β = 1 unless learned).
  static vertex_choice allowed(vertex_choice c, const vertex_policy_config& cfg) {
    if ((c.use == vertex_use::plain && !cfg.plain) ||
        (c.use == vertex_use::lobe_sampling && !cfg.lobe_sampling) ||
        (c.use == vertex_use::blend && !(cfg.blend > 0.0f)))
      c.use = vertex_use::cache;
    if (!cfg.learn_beta) c.beta = 1.0f;
    if (c.use == vertex_use::plain) c.beta = 0.0f;
    return c;
  }
  // The choice for the next stage, given this one's: the least moment, a tie going to the
  // cheaper use (plain, then lobe sampling, then the strategy's ε); the current use is kept
  // unless the best is (1 + hysteresis) times lower.
  vertex_choice choose(const vertex_choice& current, const vertex_policy_config& cfg) const {
    if (!cfg.enabled) return {};
    if (count_ < cfg.min_count) return current;
    auto beta = [&](int s) { return cfg.learn_beta ? float(best_beta(s)) : 1.0f; };
    constexpr int n = 4;
    const vertex_choice options[n] = {{vertex_use::plain, 0.0f},
                                      {vertex_use::lobe_sampling, beta(density_lobe)},
                                      {vertex_use::cache, beta(density_mixture)},
                                      {vertex_use::blend, beta(density_blend)}};
    const bool allowed[n] = {cfg.plain, cfg.lobe_sampling, true, cfg.blend > 0.0f};
    int best = 2;  // the cache is always allowed
    double least = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n; ++i)  // strictly less: a tie stays with the cheaper
      if (allowed[i] && moment(options[i]) < least) {
        best = i;
        least = moment(options[i]);
      }
    if (!std::isfinite(least)) return current;
    for (int i = 0; i < n; ++i)
      if (allowed[i] && options[i].use == current.use &&
          !(least * (1.0 + double(cfg.hysteresis)) < moment(options[i])))
        return options[i];
    return options[best];
  }

 private:
  float m_[policy_densities][3] = {};
  std::uint32_t count_ = 0;
};

}  // namespace smc
