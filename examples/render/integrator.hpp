// The reference medium integrator for the testbed: three unbiased estimators of the radiance
// along a ray, each with the cache used through one of the six strategies (mc = is0_cv0).
//   free_flight (A, eq. 7, Fig. 2): analog distance sampling; at every collision the
//              in-scatter estimator runs, recursively, and records.
//   ray_march   (B, eq. 8-9): steps of optical depth `optical_step`; the scattering point in a
//              step is drawn ∝ e^{-σ_t s} on [0, Δ]; one new ray per step over the 1 + 4π
//              domain; every step records.
//   ray_cv      (C, method.md §8): per segment [0, d] in the medium, with T = e^{-σ_t d},
//              T·L_b + α·G'_ray + α(1 - T)·(L̂_i(x) - G'(x)), G'_ray the exact integral of a
//              piecewise-constant G' over the octree pieces the segment crosses (the leaves,
//              or the nodes at ray_cv_level: a coarser G' bounds the traversal cost), the
//              distance forced ∝ σ_t e^{-σ_t t} on [0, d], L̂_i the in-scatter SMC estimate.
//              Russian roulette on the residual, survival α(1 - T), keeps the recursion
//              finite and unbiased.
// Paths are cut after max_bounces scattering events (1000 by default: never reached on the
// testbed, documented as the only approximation).
#pragma once

#include "scene.hpp"

#include <smc/estimator.hpp>
#include <smc/random.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

namespace render {

enum class estimator_kind { free_flight, ray_march, ray_cv };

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
  float optical_step = 0.3f;  // ray-march step Δ·σ_t
  float defensive = 0.1f;     // ε of the is1 mixture (1 - ε)·p_cache + ε·p_phase
  // ray-cv: the octree level of the ray control variate's piecewise-constant G' (below it,
  // a node stands for its subtree by a fixed representative leaf); -1: the leaves themselves.
  int ray_cv_level = -1;
  int max_bounces = 1000;
};

// Per-thread counters, merged after each pass.
struct path_stats {
  std::uint64_t paths = 0;
  std::uint64_t vertices = 0;  // estimator queries (collisions, steps, forced scatterings)
  float max_weight = 0.0f;     // largest Φ/p seen (the importance weight vs. the phase function)
  void merge(const path_stats& o) {
    paths += o.paths;
    vertices += o.vertices;
    max_weight = std::max(max_weight, o.max_weight);
  }
};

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
        step_(cache, s.defensive) {}

  // Radiance arriving at r.o from direction r.d (i.e. along the ray, towards its origin).
  template <typename Recorder>
  glm::vec3 radiance(const ray& r, smc::pcg32& rng, Recorder& rec, path_stats& st) const {
    ++st.paths;
    switch (settings_.kind) {
      case estimator_kind::free_flight:
        return free_flight(r, rng, rec, st, 0);
      case estimator_kind::ray_march:
        return march_ray(r, rng, rec, st, 0);
      case estimator_kind::ray_cv:
      default:
        return ray_cv(r, rng, rec, st, 0);
    }
  }

 private:
  static constexpr bool uses_cv = Strategy::control_variate != smc::cv_order::none;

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
    const glm::vec2 u{rng.next_float(), rng.next_float()};
    const auto s = inscatter_.begin(x, -r.d, phase_, u);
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
    const glm::vec3 u{rng.next_float(), rng.next_float(), rng.next_float()};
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

  // C: the ray control variate with forced scattering.
  template <typename Rec>
  glm::vec3 ray_cv(const ray& r, smc::pcg32& rng, Rec& rec, path_stats& st, int bounce) const {
    float t0, t1;
    if (!scene_.clip(r, t0, t1)) return scene_.background(r.d);
    const float sigma = scene_.sigma_t, alpha = scene_.albedo;
    const float T = std::exp(-sigma * (t1 - t0));
    const float t = t0 + std::min(truncated_exp_sample(rng, 1.0f - T), t1 - t0);
    const glm::vec3 x = r.o + t * r.d;
    const glm::vec2 u{rng.next_float(), rng.next_float()};
    // G_ray = Σ over the pieces of G' crossed: G'·(e^{-σ(t_in - t0)} - e^{-σ(t_out - t0)}), with
    // G' the mean of the leaf (or, above ray_cv_level, of the node's representative leaf)
    glm::vec3 g_ray(0.0f), g_at_x(0.0f);
    const auto& tree = cache_.tree();
    const std::uint32_t level =
        settings_.ray_cv_level < 0 ? ~0u : std::uint32_t(settings_.ray_cv_level);
    auto piece_mean = [&](std::uint32_t node) {
      return cache_.leaf(tree.first_leaf_below(node)).mean();
    };
    if constexpr (uses_cv) {
      float e_in = 1.0f;  // e^{-σ(t_in - t0)}, carried from one piece to the next
      tree.for_each_node_along(r.o, r.d, t0, t1, level, [&](float, float b, std::uint32_t node) {
        const float e_out = std::exp(-sigma * (b - t0));
        g_ray += piece_mean(node) * (e_in - e_out);
        e_in = e_out;
      });
      g_at_x = piece_mean(tree.locate_at_level(x, level));
    }
    // same state as G_ray: no record reaches the cache between the two
    const auto s = inscatter_.begin(x, -r.d, phase_, u);
    note(st, s);
    const glm::vec3 result = T * scene_.background(r.d) + alpha * g_ray;
    // Russian roulette on the residual (f - g)/p, not on L: the coin's variance then shrinks
    // with the residual as the cache learns. Survival q = α(1 - T), weight α(1 - T)/q = 1.
    const float q = alpha * (1.0f - T);
    if (!(bounce < settings_.max_bounces && rng.next_float() < q)) return result;
    const glm::vec3 L = ray_cv({x, s.direction()}, rng, rec, st, bounce + 1);
    inscatter_.record(s, L, rec);
    // the in-scatter estimate of L_i(x) minus the G' that G_ray integrated at x
    return result + (inscatter_.value(s, L) - g_at_x);
  }

  const testbed& scene_;
  const cache_type& cache_;
  integrator_settings settings_;
  smc::isotropic_phase phase_;
  smc::inscatter_estimator<Strategy> inscatter_;
  smc::step_estimator<Strategy> step_;
};

}  // namespace render
