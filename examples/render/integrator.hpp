// The reference medium integrator for the testbed: three unbiased estimators of the radiance
// along a ray, each with the cache used through one of the six strategies (mc = is0_cv0).
//   free_flight (A, eq. 7, Fig. 2): analog distance sampling; at every collision the
//              in-scatter estimator runs, recursively, and records.
//   ray_march   (B, eq. 8-9): steps of optical depth `optical_step`; the scattering point in a
//              step is drawn ∝ e^{-σ_t s} on [0, Δ]; one new ray per step over the 1 + 4π
//              domain; every step records.
//   ray_cv      (C, method.md §8): smc::ray_estimator on every segment in the medium:
//              T·L_b + W·∫G' + (W/s)·Σ_j (L̂_i(x_j) - G'(x_j)), W = α(1 - T), the forced
//              points stratified along the segment, s continuations in expectation chosen by
//              the splitting policy (smc/splitting.hpp): roulette (s = W, the default),
//              efficiency (EARS-style, from the leaves' residual moments and the pixel's
//              variance and cost, which the renderer passes as a pixel_guide).
// Paths are cut after max_bounces scattering events (1000 by default: never reached on the
// testbed, documented as the only approximation).
#pragma once

#include "scene.hpp"

#include <smc/estimator.hpp>
#include <smc/random.hpp>
#include <smc/ray_estimator.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

namespace render {

enum class estimator_kind { free_flight, ray_march, ray_cv };
enum class splitting_kind { roulette, efficiency };

inline const char* estimator_name(estimator_kind k) {
  return k == estimator_kind::free_flight
             ? "free-flight"
             : (k == estimator_kind::ray_march ? "ray-march" : "ray-cv");
}
inline bool parse_estimator(const std::string& s, estimator_kind& k) {
  if (s == "free-flight")
    k = estimator_kind::free_flight;
  else if (s == "ray-march")
    k = estimator_kind::ray_march;
  else if (s == "ray-cv")
    k = estimator_kind::ray_cv;
  else
    return false;
  return true;
}

struct integrator_settings {
  estimator_kind kind = estimator_kind::ray_cv;
  float optical_step = 0.3f;                 // ray-march step Δ·σ_t
  float defensive = smc::default_defensive;  // ε of the is1 mixture (1 - ε)·p_cache + ε·p_phase
  // ray-cv: G' through K knots along the ray (knots > 0), or (knots = 0) piecewise constant
  // on the octree nodes; either reads the nodes at ray_cv_level (-1: the leaves)
  int knots = 4;
  int deep_knots = 0;  // knots of the segments below the camera's (0: the same as knots)
  int ray_cv_level = -1;
  splitting_kind splitting = splitting_kind::roulette;
  // s = camera_split·W on the camera segment: its stratified forced points share the camera
  // ray and its control variate (docs/results.md, "Equal time": 5 is the measured optimum)
  float camera_split = 5.0f;
  float s_min = 0.05f, s_max = 4.0f;  // efficiency: the clamp of s
  int max_bounces = 1000;
};

// What the efficiency policy needs to know about the pixel a path belongs to (renderer.hpp
// keeps it from the previous passes): the variance and cost of one of its samples, and the
// cost of one continuation with everything below it (costs in segments).
struct pixel_guide {
  float variance = 0.0f;  // 0: unknown (the roulette policy is used)
  float cost = 1.0f;
  float continuation_cost = 1.0f;
};

// Per-thread counters, merged after each pass.
struct path_stats {
  std::uint64_t paths = 0;
  std::uint64_t vertices = 0;  // estimator queries (collisions, steps, forced scatterings)
  std::uint64_t segments = 0;  // ray-cv: segments estimated (camera rays included)
  float max_weight = 0.0f;     // largest Φ/p seen (the importance weight vs. the phase function)
  void merge(const path_stats& o) {
    paths += o.paths;
    vertices += o.vertices;
    segments += o.segments;
    max_weight = std::max(max_weight, o.max_weight);
  }
};

// Three uniform numbers in a fixed order (an estimator's u; function arguments would leave
// the order of the draws unspecified). The wavefront tests draw them the same way.
inline glm::vec3 next3(smc::pcg32& rng) {
  const float a = rng.next_float(), b = rng.next_float();
  return {a, b, rng.next_float()};
}

template <typename Strategy>
class integrator {
 public:
  using cache_type = smc::radiance_cache<glm::vec3>;

  // The cache is only read here; records go to the recorder passed to radiance(). With a
  // staged recorder per thread any number of threads may call radiance() at once.
  integrator(const testbed& scene, const cache_type& cache, const integrator_settings& s)
      : scene_(scene),
        cache_(cache),
        settings_(s),
        inscatter_(cache, s.defensive),
        step_(cache, s.defensive),
        ray_(cache, ray_config(s)),
        deep_(cache, ray_config(s, true)) {}

  static smc::ray_cv_config ray_config(const integrator_settings& s, bool deep = false) {
    smc::ray_cv_config c;
    c.defensive = s.defensive;
    const int knots = deep && s.deep_knots > 0 ? s.deep_knots : s.knots;
    c.control = knots > 0 ? smc::ray_cv_config::control_kind::knots
                          : smc::ray_cv_config::control_kind::octree;
    if (knots > 0) c.knots = std::uint32_t(knots);
    c.level = s.ray_cv_level < 0 ? ~std::uint32_t(0) : std::uint32_t(s.ray_cv_level);
    return c;
  }

  // Radiance arriving at r.o from direction r.d (i.e. along the ray, towards its origin).
  template <typename Recorder>
  glm::vec3 radiance(const ray& r, smc::pcg32& rng, Recorder& rec, path_stats& st,
                     const pixel_guide& guide = {}) const {
    ++st.paths;
    switch (settings_.kind) {
      case estimator_kind::free_flight:
        return free_flight(r, rng, rec, st, 0);
      case estimator_kind::ray_march:
        return march_ray(r, rng, rec, st, 0);
      case estimator_kind::ray_cv:
      default:
        return ray_cv(r, rng, rec, st, 0, 1.0f, guide);
    }
  }

 private:
  float exp_sample(smc::pcg32& rng) const {
    return -std::log1p(-rng.next_float()) / scene_.sigma_t;
  }
  // Distance ∝ σ e^{-σ t} on [0, len], with 1 - e^{-σ len} = one_minus_t.
  float truncated_exp_sample(smc::pcg32& rng, float one_minus_t) const {
    return -std::log1p(-rng.next_float() * one_minus_t) / scene_.sigma_t;
  }
  template <typename S>
  static void note(path_stats& st, const S& s) {
    ++st.vertices;
    st.max_weight = std::max(st.max_weight, s.weight());
  }

  // A: analog free flight; α·(G + (f - g)/p) at each collision.
  template <typename Rec>
  glm::vec3 free_flight(const ray& r, smc::pcg32& rng, Rec& rec, path_stats& st, int bounce) const {
    float t0, t1;
    if (!scene_.clip(r, t0, t1)) return scene_.background(r.d);
    const float t = t0 + exp_sample(rng);
    if (!(t < t1)) return scene_.background(r.d);
    if (bounce >= settings_.max_bounces) return glm::vec3(0.0f);
    const glm::vec3 x = r.o + t * r.d;
    const auto s = inscatter_.begin(x, -r.d, phase_, next3(rng));
    note(st, s);
    const glm::vec3 L = free_flight({x, s.direction()}, rng, rec, st, bounce + 1);
    inscatter_.record(s, L, rec);
    return scene_.albedo * inscatter_.value(s, L);
  }

  // B: stochastic ray marching, one step estimate per step, recursively along the ray.
  template <typename Rec>
  glm::vec3 march_ray(const ray& r, smc::pcg32& rng, Rec& rec, path_stats& st, int bounce) const {
    float t0, t1;
    if (!scene_.clip(r, t0, t1)) return scene_.background(r.d);
    return march(r, t0, t1, rng, rec, st, bounce);
  }
  template <typename Rec>
  glm::vec3 march(const ray& r, float t, float t1, smc::pcg32& rng, Rec& rec, path_stats& st,
                  int bounce) const {
    if (!(t < t1)) return scene_.background(r.d);
    const float delta = settings_.optical_step / scene_.sigma_t;
    const float len = std::min(delta, t1 - t);
    const float k_t = std::exp(-scene_.sigma_t * len);
    const float k_s = (1.0f - k_t) * scene_.albedo;
    const glm::vec3 x = r.o + (t + std::min(truncated_exp_sample(rng, 1.0f - k_t), len)) * r.d;
    const glm::vec4 u{rng.next_float(), rng.next_float(), rng.next_float(), rng.next_float()};
    const auto s = step_.begin(x, r.d, k_t, k_s, phase_, u);
    note(st, s);
    glm::vec3 L(0.0f);
    if (!s.scattered)
      L = march(r, t + len, t1, rng, rec, st, bounce);
    else if (bounce < settings_.max_bounces)
      L = march_ray({x, s.direction()}, rng, rec, st, bounce + 1);
    step_.record(s, L, rec);
    return step_.value(s, L);
  }

  // C: the ray control variate (smc::ray_estimator) on the segment inside the box. beta is
  // the factor of this segment's estimate in the pixel.
  template <typename Rec>
  glm::vec3 ray_cv(const ray& r, smc::pcg32& rng, Rec& rec, path_stats& st, int bounce, float beta,
                   const pixel_guide& guide) const {
    float t0, t1;
    if (!scene_.clip(r, t0, t1)) return scene_.background(r.d);
    ++st.segments;
    const glm::vec2 u{rng.next_float(), rng.next_float()};
    const smc::ray_estimator<Strategy>& est = bounce == 0 ? ray_ : deep_;
    auto begin = [&](const auto& policy) {
      return est.begin(r.o, r.d, t0, t1, scene_.sigma_t, scene_.albedo, policy, u);
    };
    // efficiency: EARS below the camera segment; on it too unless camera_split fixes it
    const bool efficient = settings_.splitting == splitting_kind::efficiency &&
                           guide.variance > 0.0f &&
                           !(bounce == 0 && settings_.camera_split != 1.0f);
    // roulette on the residual (s = W) below the camera segment, s = camera_split·W on it
    const auto seg =
        efficient ? begin(efficiency(beta, guide, bounce))
                  : begin(smc::residual_splitting{bounce == 0 ? settings_.camera_split : 1.0f});
    glm::vec3 result = seg.base(scene_.background(r.d));
    if (bounce >= settings_.max_bounces) return result;
    for (std::uint32_t j = 0; j < seg.continuations; ++j) {
      const auto c = est.scatter(seg, j, phase_, next3(rng));
      note(st, c.scatter);
      const glm::vec3 L =
          ray_cv({c.position(), c.direction()}, rng, rec, st, bounce + 1, beta * c.weight(), guide);
      result += est.finish(c, L, rec);
    }
    return result;
  }

  // The efficiency policy of one segment: splitting (s > 1) only on the camera segment, so
  // that the path tree cannot grow without bound (s_max_deep ≤ 1 below it: roulette only).
  smc::efficiency_splitting efficiency(float beta, const pixel_guide& guide, int bounce) const {
    smc::efficiency_splitting policy;
    policy.throughput = beta;
    policy.pixel_variance = guide.variance;
    policy.pixel_cost = guide.cost;
    policy.continuation_cost = guide.continuation_cost;
    policy.s_min = settings_.s_min;
    policy.s_max = bounce == 0 ? settings_.s_max : std::min(settings_.s_max, 1.0f);
    return policy;
  }

  const testbed& scene_;
  const cache_type& cache_;
  integrator_settings settings_;
  smc::isotropic_phase phase_;
  smc::inscatter_estimator<Strategy> inscatter_;
  smc::step_estimator<Strategy> step_;
  smc::ray_estimator<Strategy> ray_, deep_;  // the camera segment's, and the others'
};

}  // namespace render
