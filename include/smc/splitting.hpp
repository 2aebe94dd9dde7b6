// Russian roulette and splitting for the ray estimator (beyond the paper; method.md,
// "Roulette and splitting"). A policy maps what begin() knows about a segment, before any
// trace, to s, the expected number of continuations (ray_estimator.hpp: n = ⌊s⌋ + [ξ < s - ⌊s⌋],
// each continuation weighted W/s). Any s > 0 that does not depend on the traced radiance keeps
// the estimate unbiased; the policies differ only in cost and variance.
//
//   residual_splitting     s = k·W. k = 1 (residual_roulette, the default): survival
//                          α(1 - T) on a homogeneous segment, continuation weight 1, blind
//                          to what the cache knows; k > 1 splits (e.g. on a camera segment,
//                          whose stratified forced points then share one camera ray and one
//                          control variate: docs/results.md, "The camera split across scenes").
//   weight_window          s = k·W·f(β) for a segment of throughput β to the pixel: f = 1
//                          inside [β_low, β_high], β/β_high above it (split: each continuation
//                          leaves at β_high/k), β/β_low below it (roulette: survivors at β_low).
//                          Booth's weight windows on the path: no product of importance weights
//                          can grow or shrink without bound along a long path (up to the cap of
//                          max_continuations per segment; method.md, "Deep media: bounded
//                          weights"). β_low = 0, β_high = ∞ is residual_splitting.
//   fixed_splitting        s fixed.
//   efficiency_splitting   EARS-style (Rath et al. 2022): the s that minimises the pixel
//                          estimator's variance × cost, from the residual second moment the
//                          leaves learned (M2), the throughput β of this segment to the pixel,
//                          the pixel's variance V and cost C per sample and the cost C_c of one
//                          continuation:
//                            V(s) = V_rest + β²W²·M2/s,  C(s) = C_rest + s·C_c
//                            d(V·C)/ds = 0  ⇒  s* = β·W·√M2 · √(C / (V·C_c)),
//                          with V, C taken at the current policy (a fixed point EARS also uses).
//                          Floors keep young leaves learning (s = W until the leaves along the
//                          segment have seen min_count residuals) and the clamp [s_min, s_max]
//                          bounds the feedback (stronger roulette deeper → noisier L → larger M2
//                          above → more splitting there).
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>

namespace smc {

struct residual_splitting {
  float k = 1.0f;
  template <typename Segment>
  float operator()(const Segment& seg) const {
    return k * seg.scattering_weight;
  }
};
// k = 1: roulette on the residual, s = W.
using residual_roulette = residual_splitting;

struct weight_window {
  float throughput = 1.0f;  // β: the factor of this segment's estimate in the pixel
  float k = 1.0f;           // s = k·W inside the window
  float low = 0.0f, high = std::numeric_limits<float>::infinity();  // the window [β_low, β_high]

  // f(β); 1 for a NaN β (the residual_splitting it reduces to)
  float factor() const {
    if (throughput > high) return throughput / high;
    if (throughput < low) return throughput / low;
    return 1.0f;
  }
  template <typename Segment>
  float operator()(const Segment& seg) const {
    return k * seg.scattering_weight * factor();
  }
};

struct fixed_splitting {
  float s = 1.0f;
  template <typename Segment>
  float operator()(const Segment&) const {
    return s;
  }
};

struct efficiency_splitting {
  float throughput = 1.0f;         // β: this segment's estimate's factor in the pixel
  float pixel_variance = 1.0f;     // V: variance of one pixel sample (> 0)
  float pixel_cost = 1.0f;         // C: cost of one pixel sample
  float continuation_cost = 1.0f;  // C_c: cost of one continuation with everything below it
  float s_min = 0.05f, s_max = 4.0f;
  std::uint32_t min_count = 64;  // residuals a leaf must have seen before M2 is trusted

  // s* for a segment of weight W whose leaves predict the residual moment M2.
  float factor(float W, float m2) const {
    if (!(pixel_variance > 0.0f) || !(continuation_cost > 0.0f) || !(m2 >= 0.0f)) return W;
    const float s =
        throughput * W * std::sqrt(m2 * pixel_cost / (pixel_variance * continuation_cost));
    if (!(s == s)) return W;
    return s < s_min ? s_min : (s > s_max ? s_max : s);
  }

  template <typename Segment>
  float operator()(const Segment& seg) const {
    if (seg.young < min_count)
      return seg.scattering_weight;  // the floor: young leaves keep learning
    return factor(seg.scattering_weight, seg.predicted_m2);
  }
};

}  // namespace smc
