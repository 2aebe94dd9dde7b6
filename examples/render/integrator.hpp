// The reference integrator: unbiased estimators of the radiance along a ray, each with the
// cache used through one of the six strategies (mc = is0_cv0). The class holds what the
// transports share — the settings (one table: settings.hpp), the medium
// (participating_medium.hpp), the lighting (lighting.hpp: next-event estimation with MIS, the
// sun), the estimators — and each transport is in its own file, with a path_context
// (path_context.hpp) passed down the recursion:
//   transports/free_flight.hpp  A (eq. 7, Fig. 2): analog distance sampling (delta tracking in
//                               a voxel medium), the in-scatter estimator at every collision;
//   transports/ray_march.hpp    B (eq. 8-9): stochastic ray marching, one step estimate per
//                               step;
//   transports/ray_cv.hpp       C: the ray control variate on a segment, with roulette or
//                               splitting of its continuations (docs/method.md, "The ray control
//                               variate", "Deep media: bounded weights");
//   transports/surface.hpp      where a segment ends: the background, emission, a diffuse bounce
//                               (docs/method.md, "Surfaces");
//   bdpt.hpp                    bidirectional path tracing, no cache (strategy mc), for
//                               comparisons.
// Voxel media (docs/method.md, "Heterogeneous media"): by default the cache on the camera
// segment only, plain free flight below it (settings.deep, settings.cache_bounces). The phase
// function is the scene's Henyey-Greenstein g; settings.phase_aware (by default: when g ≠ 0)
// switches to the product form of the vertex distribution (docs/method.md, "Anisotropy").
// The recursion stops at kMaxRecursion scattering events, below which a path goes on as
// plain free flight; no path is cut unless max_bounces is set.
#pragma once

#include "bdpt.hpp"
#include "lighting.hpp"
#include "participating_medium.hpp"
#include "path_context.hpp"
#include "scene.hpp"
#include "tracing.hpp"

#include <smc/estimator.hpp>
#include <smc/random.hpp>
#include <smc/ray_estimator.hpp>
#include <smc/surface_estimator.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace render {

enum class estimator_kind { free_flight, ray_march, ray_cv, bdpt };
enum class splitting_kind { roulette, efficiency };

inline const char* estimator_name(estimator_kind k) {
  switch (k) {
    case estimator_kind::free_flight:
      return "free-flight";
    case estimator_kind::ray_march:
      return "ray-march";
    case estimator_kind::bdpt:
      return "bdpt";
    case estimator_kind::ray_cv:
    default:
      return "ray-cv";
  }
}
inline bool parse_estimator(const std::string& s, estimator_kind& k) {
  if (s == "free-flight")
    k = estimator_kind::free_flight;
  else if (s == "ray-march")
    k = estimator_kind::ray_march;
  else if (s == "ray-cv")
    k = estimator_kind::ray_cv;
  else if (s == "bdpt")
    k = estimator_kind::bdpt;
  else
    return false;
  return true;
}
struct integrator_settings {
  estimator_kind kind = estimator_kind::ray_cv;
  float optical_step = 0.3f;                 // ray-march step Δ·σ_t
  float defensive = smc::default_defensive;  // ε of the is1 mixture (1 - ε)·p_cache + ε·p_phase
  // ray-cv: G' through K knots along the ray (knots > 0), or (knots = 0) piecewise constant
  // on the octree nodes; either reads the nodes at ray_cv_level (unset: the leaves)
  int knots = 4;
  int deep_knots = 0;  // knots of the segments below the camera's (0: the same as knots;
                       // unused when deep is free flight)
  std::optional<int> ray_cv_level;
  // ray-cv continuations; unset: the residual roulette, which a timed render's tuning window
  // races against the efficiency splitting (renderer.hpp)
  std::optional<splitting_kind> splitting;
  // s = camera_split·W on the camera segment: its stratified forced points share the camera
  // ray and its control variate. Unset (auto): 5 in a scene of medium alone, 2 with
  // surfaces, where every continuation costs surface vertices too (docs/results.md, "The
  // camera split across scenes")
  std::optional<float> camera_split;
  float s_min = 0.05f, s_max = 4.0f;  // efficiency: the clamp of s
  // roulette: the weight window on a segment's throughput β (smc::weight_window), in units of
  // 1/camera_split (the weight a camera-segment continuation starts with); 0 and ∞: no window
  float window_low = 0.5f, window_high = 5.0f;
  // surfaces: ε of the mixture (1 - ε)·p_cache + ε·p_cosine (bounds the weight by ρ/ε)
  float surface_defensive = 0.3f;
  bool nee = false;  // next-event estimation of the emitters, MIS (balance) with the tracing
  // a control variate and is1 sampling that follow the phase function (smc::inscatter_estimator;
  // method.md, "Anisotropy"); unset: on iff the medium's phase function is anisotropic (g ≠ 0)
  std::optional<bool> phase_aware;
  // and how: harmonic (O(1) per vertex; the cache keeps its leaves' harmonics) or product
  // (the cell-constant c_k·Φ_k and q_k·Φ_k sampling, O(cells))
  smc::phase_method phase_method = smc::phase_method::harmonic;
  // free flight: from this many collisions on, Russian roulette (continue with probability α)
  // ends paths that only absorption would end (a closed room)
  int roulette_depth = 8;
  // ray-cv: the estimator below the path's first ray (ray_cv or free_flight). Unset: free
  // flight in a voxel medium (method.md, "Heterogeneous media"), else ray_cv
  std::optional<estimator_kind> deep;
  // free flight (and the surfaces it reaches): the cache is read and recorded at vertices of
  // fewer than this many scattering events before them, plain MC (phase or cosine sampling, no
  // record) deeper. Unset (auto): 1 under a ray-cv camera segment with free flight below it (the
  // cache on the camera segment only, its forced points and a surface it ends at: method.md,
  // "Heterogeneous media"), else no limit. Strategies without a cache ignore it
  std::optional<int> cache_bounces;
  // cut paths after this many scattering events (a biased study: 1 is single scattering);
  // by default none (the recursion is bounded by kMaxRecursion instead, unbiased)
  int max_bounces = std::numeric_limits<int>::max();
};

template <typename Strategy>
class integrator {
 public:
  using cache_type = smc::radiance_cache<glm::vec3>;

  // The cache is only read here; records go to the recorder passed to radiance(). With a
  // staged recorder per thread any number of threads may call radiance() at once.
  integrator(const world& scene, const cache_type& cache, const integrator_settings& s)
      : scene_(scene),
        settings_(resolve(scene, s)),
        lights_(scene, s.nee),
        medium_(scene.medium()),
        phase_(scene.anisotropy),
        inscatter_(cache, s.defensive, *settings_.phase_aware, s.phase_method),
        surface_(cache, s.surface_defensive),
        step_(cache, s.defensive),
        ray_(cache, ray_config(settings_)),
        deep_(cache, ray_config(settings_, true)),
        bdpt_(scene, s.roulette_depth, s.max_bounces) {}

  // The settings with every automatic choice resolved (camera split, deep estimator, cache
  // bounces).
  const integrator_settings& settings() const { return settings_; }

  // s with every automatic choice made for the scene (phase-aware, camera split, deep
  // estimator, cache bounces; ray_cv_level stays unset for the leaves) and its combinations
  // checked: std::invalid_argument if this integrator cannot run them. Resolving resolved
  // settings returns them unchanged.
  static integrator_settings resolve(const world& scene, integrator_settings s) {
    constexpr int no_limit = std::numeric_limits<int>::max();
    if (!s.phase_aware) s.phase_aware = scene.anisotropy != 0.0f;
    if (!s.camera_split) s.camera_split = auto_camera_split(scene);
    if (!(*s.camera_split > 0.0f))
      throw std::invalid_argument("the camera split must be > 0 (unset: auto)");
    if (s.ray_cv_level && *s.ray_cv_level < 0)
      throw std::invalid_argument("the ray-cv level must be >= 0 (unset: the leaves)");
    if (!s.splitting) s.splitting = splitting_kind::roulette;
    if (!s.deep) s.deep = auto_deep(scene, *s.splitting);
    if (*s.deep != estimator_kind::ray_cv && *s.deep != estimator_kind::free_flight)
      throw std::invalid_argument("the deep estimator must be ray-cv or free-flight");
    if (s.cache_bounces && *s.cache_bounces < 1)
      throw std::invalid_argument("cache-bounces must be >= 1 (unset: auto)");
    // no_limit is what auto gives the estimators that read the cache everywhere
    if (s.cache_bounces && *s.cache_bounces != no_limit &&
        (s.kind == estimator_kind::ray_march ||
         (s.kind == estimator_kind::ray_cv && *s.deep == estimator_kind::ray_cv)))
      throw std::invalid_argument(
          "cache-bounces limits free-flight vertices only (ray-march steps and ray-cv segments "
          "read the cache)");
    if (!s.cache_bounces) s.cache_bounces = auto_cache_bounces(s);
    if (*s.deep == estimator_kind::free_flight && *s.splitting == splitting_kind::efficiency)
      throw std::invalid_argument(
          "efficiency splitting needs ray-cv below the camera segment (its costs are counted "
          "in segments)");
    if (!(s.window_low >= 0.0f) || !(s.window_high > 0.0f) || !(s.window_low <= s.window_high))
      throw std::invalid_argument("the weight window needs 0 <= window-low <= window-high, > 0");
    if (s.nee && s.kind == estimator_kind::ray_march)
      throw std::invalid_argument("next-event estimation: free-flight or ray-cv only");
    if (s.kind == estimator_kind::bdpt && Strategy::uses_cache)
      throw std::invalid_argument(
          "bidirectional path tracing (bdpt) uses no cache: strategy mc only");
    return s;
  }

  // The camera split when unset.
  static float auto_camera_split(const world& scene) { return scene.has_surfaces() ? 2.0f : 5.0f; }
  // The deep estimator when unset: free flight in a voxel medium and in an optically deep
  // homogeneous one (the box's shortest side more than kDeepMedium mean free paths: method.md,
  // "Deep media: bounded weights"), ray-cv otherwise.
  static estimator_kind auto_deep(const world& scene, splitting_kind splitting) {
    const glm::vec3 size = scene.box.upper - scene.box.lower;
    const float shortest = std::min(size.x, std::min(size.y, size.z)) * scene.sigma_t;
    const bool deep = !scene.medium().homogeneous() || shortest > kDeepMedium;
    return deep && splitting == splitting_kind::roulette ? estimator_kind::free_flight
                                                         : estimator_kind::ray_cv;
  }
  // The optical size (mean free paths across the box's shortest side) from which a homogeneous
  // medium is deep: the test-bed is 6, two-lights and the window 1.2, the half-space >= 56.
  static constexpr float kDeepMedium = 20.0f;

  // The cache bounces when unset (settings.deep resolved).
  static int auto_cache_bounces(const integrator_settings& s) {
    return s.kind == estimator_kind::ray_cv && s.deep == estimator_kind::free_flight
               ? 1
               : std::numeric_limits<int>::max();
  }

  static smc::ray_cv_config ray_config(const integrator_settings& s, bool deep = false) {
    smc::ray_cv_config c;
    c.defensive = s.defensive;
    c.phase_aware = s.phase_aware.value_or(false);
    c.method = s.phase_method;
    const int knots = deep && s.deep_knots > 0 ? s.deep_knots : s.knots;
    c.g_prime = knots > 0 ? smc::ray_cv_config::g_prime_kind::knots
                          : smc::ray_cv_config::g_prime_kind::octree;
    if (knots > 0) c.knots = std::uint32_t(knots);
    c.level = s.ray_cv_level ? std::uint32_t(*s.ray_cv_level) : ~std::uint32_t(0);
    return c;
  }

  // Radiance arriving at r.o from direction r.d (i.e. along the ray, towards its origin).
  template <typename Recorder>
  glm::vec3 radiance(const ray& r, smc::pcg32& rng, Recorder& rec, path_stats& st,
                     const pixel_guide& guide = {}) const {
    ++st.paths;
    path_context<Recorder> ctx{rng, rec, st, guide};
    switch (settings_.kind) {
      case estimator_kind::free_flight:
        return free_flight(r, ctx, 0, 0.0f);
      case estimator_kind::ray_march:
        return march_ray(r, ctx, 0);
      case estimator_kind::bdpt:
        return bdpt_.radiance(r, rng, st);
      case estimator_kind::ray_cv:
      default:
        return ray_cv(r, ctx, 0, 1.0f, 0.0f);
    }
  }

 private:
  extent trace_extent(const ray& r) const { return render::trace_extent(scene_, r); }
  float collision(const ray& r, const extent& e, smc::pcg32& rng) const {
    return medium_.sample_collision(r, e.t0, e.t1, rng);
  }
  // Distance ∝ σ e^{-σ t} on [0, len], with 1 - e^{-σ len} = one_minus_t.
  static float truncated_exp_sample(smc::pcg32& rng, float one_minus_t, float sigma) {
    return -std::log1p(-rng.next_float() * one_minus_t) / sigma;
  }
  // The pieces of constant σ of a voxel medium's segment [e.t0, e.t1] (ray_estimator's input);
  // one buffer per thread, reused (no allocation once it has grown): begin() only reads it.
  const std::vector<smc::medium_piece>& pieces(const ray& r, const extent& e) const {
    thread_local std::vector<smc::medium_piece> buffer;
    buffer.clear();
    medium_.for_each_run(r, e.t0, e.t1, [&](float, float b, float sigma) {
      buffer.push_back({b, sigma, scene_.albedo});
    });
    return buffer;
  }
  template <typename S>
  static void note(path_stats& st, const S& s) {
    ++st.vertices;
    st.max_weight = std::max(st.max_weight, s.weight());
  }

  // Surfaces (transports/surface.hpp). The diffuse vertex where r meets its surface: the
  // point, the emission r sees there, the side's normal, and the continuation's probability
  // q = continue_scale·ρ_max.
  struct surface_point {
    const material* m = nullptr;
    glm::vec3 emitted{0.0f}, n{0.0f}, x{0.0f};
    float q = 0.0f;
    bool scatters = false;  // reflects, within max_bounces
  };
  // A plain vertex's part of the radiance, affine in the radiance L_next of its continuation:
  // L + weight·L_next, the continuation traced along `next` (density pdf) if `traced`.
  struct plain_step {
    glm::vec3 L{0.0f}, weight{0.0f};
    ray next{};
    float pdf = 0.0f;
    bool traced = false;
  };
  // A cached surface vertex's distribution part: its light samples, G, and the sample drawn
  // with probability q.
  struct surface_vertex {
    glm::vec3 direct{0.0f}, G{0.0f};
    std::optional<smc::vertex_sample<glm::vec3>> sample;
  };
  surface_point at_surface(const ray& r, const extent& e, float continue_scale, float trace_pdf,
                           int bounce) const;
  bool cached_surface(const surface_point& p, int bounce) const;
  plain_step plain_surface(const ray& r, const surface_point& p, smc::pcg32& rng,
                           path_stats& st) const;
  template <typename Rec, typename Trace>
  glm::vec3 exit_radiance(const ray& r, const extent& e, float continue_scale, float trace_pdf,
                          path_context<Rec>& ctx, int bounce, Trace&& trace) const;
  template <typename Rec, typename Trace>
  plain_step surface_step(const ray& r, const extent& e, float continue_scale, float trace_pdf,
                          path_context<Rec>& ctx, int bounce, Trace&& trace) const;
  template <typename Rec, typename Trace>
  glm::vec3 cached_surface_radiance(const ray& r, const surface_point& p, path_context<Rec>& ctx,
                                    Trace&& trace) const;
  // (not inlined: its 2-KB lobe table stays out of the recursion's frames)
  [[gnu::noinline]] surface_vertex cached_surface_vertex(const ray& r, const surface_point& p,
                                                         smc::pcg32& rng) const;

  // A: free flight (transports/free_flight.hpp).
  template <typename Rec>
  glm::vec3 free_flight(ray r, path_context<Rec>& ctx, int bounce, float trace_pdf) const;
  // (not inlined: its 2-KB lobe table stays out of free_flight's frame)
  [[gnu::noinline]] smc::vertex_sample<glm::vec3> cached_vertex(const glm::vec3& x,
                                                                const glm::vec3& wo,
                                                                smc::pcg32& rng,
                                                                glm::vec3& direct) const;

  // B: ray marching (transports/ray_march.hpp).
  template <typename Rec>
  glm::vec3 march_ray(const ray& r, path_context<Rec>& ctx, int bounce) const;
  template <typename Rec>
  glm::vec3 march_exit(const ray& r, const extent& e, path_context<Rec>& ctx, int bounce) const;
  template <typename Rec>
  glm::vec3 march(const ray& r, const extent& e, float t, path_context<Rec>& ctx, int bounce) const;

  // C: the ray control variate (transports/ray_cv.hpp). beta is the factor of the segment's
  // estimate in the pixel; trace_pdf the density its origin traced it with.
  template <typename Rec>
  glm::vec3 ray_cv(const ray& r, path_context<Rec>& ctx, int bounce, float beta,
                   float trace_pdf) const;
  template <typename Rec>
  glm::vec3 ray_cv(const ray& r, const extent& e, path_context<Rec>& ctx, int bounce, float beta,
                   float trace_pdf) const;
  // A ray below the path's first one, by settings.deep (resolved in the constructor).
  template <typename Rec>
  glm::vec3 below(const ray& r, path_context<Rec>& ctx, int bounce, float beta,
                  float trace_pdf) const;
  smc::efficiency_splitting efficiency(float beta, const pixel_guide& guide, int bounce) const;
  static smc::lobe_table& lobe_table_at(int bounce);

  // Whether a free-flight or surface vertex after `bounce` scattering events reads and records
  // the cache (settings.cache_bounces, resolved in the constructor).
  // Never deeper than kMaxRecursion: below it a path goes on as plain free flight, a loop.
  bool cache_at(int bounce) const {
    return bounce < *settings_.cache_bounces && bounce < kMaxRecursion;
  }

  // Scattering events a path's recursion holds (cached vertices, ray-cv segments, ray-march
  // rays); deeper, plain free flight, which loops (method.md, "Deep media: bounded weights").
  static constexpr int kMaxRecursion = 256;

  const world& scene_;
  integrator_settings settings_;
  lighting lights_;
  participating_medium medium_;
  medium_phase phase_;
  smc::inscatter_estimator<Strategy> inscatter_;
  smc::surface_estimator<Strategy> surface_;  // with ε = surface_defensive
  smc::step_estimator<Strategy> step_;
  smc::ray_estimator<Strategy> ray_, deep_;  // the camera segment's, and the others'
  bidirectional bdpt_;
};

}  // namespace render

#include "transports/free_flight.hpp"
#include "transports/ray_cv.hpp"
#include "transports/ray_march.hpp"
#include "transports/surface.hpp"
