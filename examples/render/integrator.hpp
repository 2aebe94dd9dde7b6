// The reference integrator: three unbiased estimators of the radiance along a ray, each with
// the cache used through one of the six strategies (mc = is0_cv0).
//   free_flight (A, eq. 7, Fig. 2): analog distance sampling; at every collision the
//              in-scatter estimator runs, recursively, and records.
//   ray_march   (B, eq. 8-9): steps of optical depth `optical_step`; the scattering point in a
//              step is drawn ∝ e^{-σ_t s} on [0, Δ]; one new ray per step over the 1 + 4π
//              domain; every step records.
//   ray_cv      (C, method.md, "The ray control variate"): smc::ray_estimator on every segment in
//   the medium (in a
//              voxel medium by default on the path's first only, free flight below it):
//              T·L_end + W·∫G' + (W/s)·Σ_j (L̂_i(x_j) - G'(x_j)), W = α(1 - T), the forced
//              points stratified along the segment, s continuations in expectation chosen by
//              the splitting policy (smc/splitting.hpp): roulette (s = W within the
//              weight window on the path's throughput, the default), efficiency (EARS-style, from
//              the leaves' residual moments and the pixel's variance and cost, which the renderer
//              passes as a pixel_guide).
// Surfaces (scene.hpp, geometry.hpp; method.md "Surfaces"): a segment ends at the closest
// surface or escapes to the background. An emitter's front adds its emission (implicit light
// sampling, as the paper's Figure 4). A diffuse surface continues with Russian roulette
// (probability ρ_max, times T at a ray-cv segment's end, whose T·L_end weight it then
// absorbs) through smc::surface_estimator: the strategy's mixture with a cosine lobe, and the
// cell-constant control variate whose cosine-weighted integral is exact (G always, the
// residual under the roulette); the record goes to the same cache. Outside the cache's box,
// and for plain MC, cosine sampling.
// Next-event estimation (settings.nee) adds, at every medium and surface vertex, one light
// sample weighted against the vertex's direction density by the balance heuristic; the
// emission a traced direction then hits carries the complementary weight.
// Voxel media (medium.hpp; method.md, "Heterogeneous media"): free flight by delta tracking,
// shadow rays by ratio tracking, ray-march steps with the local σ, ray-cv on the exact voxel
// runs (of the camera segment only, by default: settings.deep; the vertices of the free flight
// below it then trace plainly, settings.cache_bounces). The sun (a directional light) is
// sampled at every vertex, like NEE, never hit. The phase function is the scene's Henyey-Greenstein
// g (isotropic at 0); settings.phase_aware (by default: when g ≠ 0) switches the in-scatter
// and ray control variates to their phase-weighted forms, and is1 to the product q_k·Φ_k. Thin
// panes (scene.hpp) are crossed by rays and shadow rays, multiplying what they carry. bdpt:
// bidirectional path tracing (bdpt.hpp), no cache (strategy mc), for comparisons.
// Long paths (method.md, "Deep media: bounded weights"): below the camera segment a ray-cv
// segment's continuations follow a weight window on the path's throughput (roulette below it,
// splitting above); free flight loops over its plain vertices and the recursion stops at
// kMaxRecursion scattering events, below which the path goes on as plain free flight. No path
// is cut unless max_bounces is set.
#pragma once

#include "bdpt.hpp"
#include "lighting.hpp"
#include "participating_medium.hpp"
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
// The deep estimator's value: "auto" (unset) or an estimator's name; false if neither (the
// integrator refuses kinds other than ray-cv and free-flight).
inline bool parse_deep(const std::string& s, std::optional<estimator_kind>& deep) {
  estimator_kind k = estimator_kind::ray_cv;
  if (s == "auto")
    deep.reset();
  else if (parse_estimator(s, k))
    deep = k;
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
  splitting_kind splitting = splitting_kind::roulette;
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
  // the in-scatter estimates' control variate c_k·Φ(ω_o, ω_k) and is1's product sampling
  // q_k·Φ_k (smc::inscatter_estimator; method.md, "Anisotropy"); unset: on iff the medium's
  // phase function is anisotropic (g ≠ 0)
  std::optional<bool> phase_aware;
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

// What the efficiency policy needs to know about the pixel a path belongs to (renderer.hpp
// keeps it from the previous passes): the variance and cost of one of its samples, and the
// cost of one continuation with everything below it (costs in segments).
struct pixel_guide {
  float variance = 0.0f;  // 0: unknown (the roulette policy is used)
  float cost = 1.0f;
  float continuation_cost = 1.0f;
};

template <typename Strategy>
class integrator {
 public:
  using cache_type = smc::radiance_cache<glm::vec3>;

  // The cache is only read here; records go to the recorder passed to radiance(). With a
  // staged recorder per thread any number of threads may call radiance() at once.
  integrator(const world& scene, const cache_type& cache, const integrator_settings& s)
      : scene_(scene),
        cache_(cache),
        settings_(resolve(scene, s)),
        lights_(scene, s.nee),
        medium_(scene.medium()),
        phase_(scene.anisotropy),
        inscatter_(cache, s.defensive, *settings_.phase_aware),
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
    if (!s.deep) s.deep = auto_deep(scene, s.splitting);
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
    if (*s.deep == estimator_kind::free_flight && s.splitting == splitting_kind::efficiency)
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
    switch (settings_.kind) {
      case estimator_kind::free_flight:
        return free_flight(r, rng, rec, st, 0, 0.0f);
      case estimator_kind::ray_march:
        return march_ray(r, rng, rec, st, 0);
      case estimator_kind::bdpt:
        return bdpt_.radiance(r, rng, st);
      case estimator_kind::ray_cv:
      default:
        return ray_cv(r, rng, rec, st, 0, 1.0f, guide, 0.0f);
    }
  }

 private:
  extent trace_extent(const ray& r) const { return render::trace_extent(scene_, r); }
  float collision(const ray& r, const extent& e, smc::pcg32& rng) const {
    return sample_collision(scene_, r, e, rng);
  }
  // Distance ∝ σ e^{-σ t} on [0, len], with 1 - e^{-σ len} = one_minus_t.
  static float truncated_exp_sample(smc::pcg32& rng, float one_minus_t, float sigma) {
    return -std::log1p(-rng.next_float() * one_minus_t) / sigma;
  }
  // The pieces of constant σ of the medium segment [e.t0, e.t1] (ray_estimator's input; one
  // piece in a homogeneous medium); one buffer per thread, reused (no allocation once it has
  // grown): begin() only reads it.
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

  // A free-flight vertex's in-scatter sample from the cache, and its light samples weighted by
  // the distribution's pdf. Not inlined: its 2-KB lobe table then stays out of free_flight's
  // frame, which the recursion keeps once per bounce.
  [[gnu::noinline]] smc::vertex_sample<glm::vec3> cached_vertex(const glm::vec3& x,
                                                                const glm::vec3& wo,
                                                                smc::pcg32& rng,
                                                                glm::vec3& direct) const {
    smc::lobe_table table;  // phase-aware: Φ at the cell centres (the product form)
    const auto d = inscatter_.distribution(x, wo, phase_, table);
    const smc::vertex_sample<glm::vec3> s = inscatter_.begin(x, d, next3(rng));
    direct = lights_.events(
        x, wo, phase_, [&](const glm::vec3& w) { return d.pdf(w); }, rng);
    return s;
  }

  // The diffuse vertex where r meets its surface: the point, the emission r sees there, the
  // side's normal, and the continuation's probability q = continue_scale·ρ_max.
  struct surface_point {
    const material* m = nullptr;
    glm::vec3 emitted{0.0f}, n{0.0f}, x{0.0f};
    float q = 0.0f;
    bool scatters = false;  // reflects, within max_bounces
  };
  surface_point at_surface(const ray& r, const extent& e, float continue_scale, float trace_pdf,
                           int bounce) const {
    const surface_hit& h = e.surface;
    surface_point p;
    p.m = &scene_.surfaces->material_of(h.material);
    const float cos_o = -glm::dot(h.normal, r.d);
    if (p.m->emits() && cos_o > 0.0f)
      p.emitted = p.m->emission * lights_.emission_weight(r, h, trace_pdf);
    p.scatters = p.m->reflects() && bounce < settings_.max_bounces;
    p.n = cos_o > 0.0f ? h.normal : -h.normal;
    p.x = h.position + kSurfaceOffset * p.n;
    p.q = std::min(1.0f, continue_scale * max_component(p.m->reflectance));
    return p;
  }
  // Whether a surface vertex reads the cache: inside the medium's box, up to cache_bounces.
  bool cached_surface(const surface_point& p, int bounce) const {
    return Strategy::uses_cache && p.scatters && cache_at(bounce) && scene_.box.contains(p.x);
  }
  // A plain vertex's part of the radiance, affine in the radiance L_next of its continuation:
  // L + weight·L_next, the continuation traced along `next` (density pdf) if `traced`.
  struct plain_step {
    glm::vec3 L{0.0f}, weight{0.0f};
    ray next{};
    float pdf = 0.0f;
    bool traced = false;
  };
  // A plain (uncached) surface vertex: its emission, light samples and, with probability q, a
  // cosine-sampled continuation weighted ρ/q.
  plain_step plain_surface(const ray& r, const surface_point& p, smc::pcg32& rng,
                           path_stats& st) const {
    plain_step b;
    b.L = p.emitted;
    if (!p.scatters) return b;
    const smc::cosine_lobe lobe{p.n};
    const glm::vec3& rho = p.m->reflectance;
    b.L += rho *
           lights_.events(
               p.x, -r.d, lobe, [&](const glm::vec3& w) { return p.q * lobe.pdf(-r.d, w); }, rng);
    if (!(rng.next_float() < p.q)) return b;
    const glm::vec3 u = next3(rng);
    const smc::phase_sample ps = lobe.sample(-r.d, {u.y, u.z});
    ++st.vertices;
    b.weight = rho * (1.0f / p.q);
    b.next = ray{p.x, ps.direction};
    b.pdf = p.q * ps.pdf;
    b.traced = true;
    return b;
  }

  // The radiance a ray brings from where it leaves the medium, through the panes after it: the
  // background, or the surface it hits (emission, and a diffuse bounce traced with probability
  // continue_scale·ρ_max). trace(child, pdf, weight) returns the radiance along child, which
  // the bounce traced with density pdf and weights by `weight` (its largest channel: the
  // factor of the child's throughput, for the weight window).
  template <typename Rec, typename Trace>
  glm::vec3 exit_radiance(const ray& r, const extent& e, float continue_scale, float trace_pdf,
                          smc::pcg32& rng, Rec& rec, path_stats& st, int bounce,
                          Trace&& trace) const {
    if (!e.hit) return e.back * scene_.background(r.d);
    const plain_step b = surface_step(r, e, continue_scale, trace_pdf, rng, rec, st, bounce, trace);
    return e.back *
           (b.traced ? b.L + b.weight * trace(b.next, b.pdf, max_component(b.weight)) : b.L);
  }
  // The surface vertex at the end of r as a step: a cached one is estimated whole (it traces
  // through `trace`) and continues no further; a plain one returns its continuation.
  template <typename Rec, typename Trace>
  plain_step surface_step(const ray& r, const extent& e, float continue_scale, float trace_pdf,
                          smc::pcg32& rng, Rec& rec, path_stats& st, int bounce,
                          Trace&& trace) const {
    const surface_point p = at_surface(r, e, continue_scale, trace_pdf, bounce);
    if (!cached_surface(p, bounce)) return plain_surface(r, p, rng, st);
    plain_step b;
    b.L = cached_surface_radiance(r, p, rng, rec, st, trace);
    return b;
  }
  // A cached surface vertex (surface_estimator): G always, the residual (f - g)/p with
  // probability q (residual roulette); the record goes to the same cache.
  template <typename Rec, typename Trace>
  glm::vec3 cached_surface_radiance(const ray& r, const surface_point& p, smc::pcg32& rng, Rec& rec,
                                    path_stats& st, Trace&& trace) const {
    const glm::vec3& rho = p.m->reflectance;
    const float q = p.q;
    const surface_vertex v = cached_surface_vertex(r, p, rng);
    const glm::vec3 L = p.emitted + rho * v.direct;
    if (!v.sample) return L + rho * v.G;
    const smc::vertex_sample<glm::vec3>& s = *v.sample;
    note(st, s);
    glm::vec3 Li(0.0f);
    if (s.traced()) {
      Li = trace(ray{p.x, s.direction()}, q * s.pdf, max_component(rho) * s.weight() / q);
      surface_.record(s, Li, rec);
    }
    return L + rho * (v.G + (surface_.value(s, Li) - v.G) * (1.0f / q));
  }
  // Its distribution's part: the light samples weighted by q·pdf, G, and the sample drawn with
  // probability q. Not inlined, for its 2-KB lobe table (as cached_vertex).
  struct surface_vertex {
    glm::vec3 direct{0.0f}, G{0.0f};
    std::optional<smc::vertex_sample<glm::vec3>> sample;
  };
  [[gnu::noinline]] surface_vertex cached_surface_vertex(const ray& r, const surface_point& p,
                                                         smc::pcg32& rng) const {
    const smc::surface_lobe lobe{p.n};
    smc::lobe_table table;
    const auto d = surface_.distribution(p.x, -r.d, lobe, table);
    surface_vertex v;
    v.direct = lights_.events(
        p.x, -r.d, lobe, [&](const glm::vec3& w) { return p.q * d.pdf(w); }, rng);
    v.G = d.integral();
    if (rng.next_float() < p.q) v.sample = surface_.begin(p.x, d, next3(rng));
    return v;
  }

  // A: analog free flight; α·(G + (f - g)/p) at each collision, from roulette_depth
  // collisions on α·G + (f - g)/p with probability α (Russian roulette on the residual).
  // A loop: plain vertices (no cache) add β·(their offset) and multiply the throughput β by
  // their weight; a cached vertex recurses (its record needs the radiance it traced), so the
  // stack holds the cached vertices only (at most kMaxRecursion: cache_at()). A non-finite
  // radiance (never made by these scenes) now reaches the first cached vertex above it, whose
  // finish() rejects it, or the pixel.
  template <typename Rec>
  glm::vec3 free_flight(ray r, smc::pcg32& rng, Rec& rec, path_stats& st, int bounce,
                        float trace_pdf) const {
    glm::vec3 sum(0.0f), beta(1.0f);
    auto next = [&](const ray& child, float pdf, float) {
      return free_flight(child, rng, rec, st, bounce + 1, pdf);
    };
    for (;; ++bounce) {
      const extent e = trace_extent(r);
      beta *= e.front;
      const float t = e.medium ? collision(r, e, rng) : e.t1;
      if (!e.medium || !(t < e.t1)) {  // leaves the medium: the background or a surface
        if (!e.hit) return sum + beta * e.back * scene_.background(r.d);
        beta *= e.back;
        const plain_step b = surface_step(r, e, 1.0f, trace_pdf, rng, rec, st, bounce, next);
        sum += beta * b.L;
        if (!b.traced) return sum;
        beta *= b.weight;
        r = b.next;
        trace_pdf = b.pdf;
        continue;
      }
      if (bounce >= settings_.max_bounces) return sum;
      const glm::vec3 x = r.o + t * r.d;
      const float a = scene_.albedo;
      const bool roulette = bounce >= settings_.roulette_depth && a < 1.0f;
      if (Strategy::uses_cache && cache_at(bounce)) {
        glm::vec3 direct(0.0f);
        const smc::vertex_sample<glm::vec3> s = cached_vertex(x, -r.d, rng, direct);
        note(st, s);
        if (roulette && !(rng.next_float() < a)) return sum + beta * (a * (s.G + direct));
        const glm::vec3 L = next({x, s.direction()}, s.pdf, 1.0f);
        inscatter_.record(s, L, rec);
        const glm::vec3 v = inscatter_.value(s, L);
        return sum + beta * (roulette ? a * (s.G + direct) + (v - s.G) : a * (v + direct));
      }
      // plain MC: not recorded (begin_phase); its value a·(direct + (Φ/p)·L)
      const auto s = inscatter_.begin_phase(x, -r.d, phase_, next3(rng));
      const glm::vec3 direct = lights_.events(
          x, -r.d, phase_, [&](const glm::vec3& w) { return phase_.pdf(-r.d, w); }, rng);
      note(st, s);
      sum += beta * (a * direct);
      if (roulette && !(rng.next_float() < a)) return sum;
      beta *= (roulette ? 1.0f : a) * s.weight();
      r = {x, s.direction()};
      trace_pdf = s.pdf;
    }
  }

  // B: stochastic ray marching, one step estimate per step, recursively along the ray.
  template <typename Rec>
  glm::vec3 march_ray(const ray& r, smc::pcg32& rng, Rec& rec, path_stats& st, int bounce) const {
    if (bounce >= kMaxRecursion) return free_flight(r, rng, rec, st, bounce, 0.0f);
    const extent e = trace_extent(r);
    if (!e.medium) return e.front * march_exit(r, e, rng, rec, st, bounce);
    return e.front * march(r, e, e.t0, rng, rec, st, bounce);
  }
  template <typename Rec>
  glm::vec3 march_exit(const ray& r, const extent& e, smc::pcg32& rng, Rec& rec, path_stats& st,
                       int bounce) const {
    return exit_radiance(
        r, e, 1.0f, 0.0f, rng, rec, st, bounce,
        [&](const ray& child, float, float) { return march_ray(child, rng, rec, st, bounce + 1); });
  }
  template <typename Rec>
  glm::vec3 march(const ray& r, const extent& e, float t, smc::pcg32& rng, Rec& rec, path_stats& st,
                  int bounce) const {
    // Steps along the ray in a loop, kept on a per-thread stack of steps (reused: no
    // allocation once it has grown) until the radiance behind them is known; then recorded
    // and valued backwards, as the recursion over single steps would (the same draws and
    // records, in the same order), with one stack frame per ray (a ray through a deep medium
    // takes thousands of steps). A scattered step's ray pushes its steps above these.
    struct kept {
      typename smc::step_estimator<Strategy>::sample step;
      glm::vec3 sun;
    };
    thread_local std::vector<kept> steps;
    const std::size_t first = steps.size();
    glm::vec3 L(0.0f);
    for (;;) {
      if (!(t < e.t1)) {
        L = march_exit(r, e, rng, rec, st, bounce);
        break;
      }
      // the step's σ: the run's at t (an empty run is passed whole)
      const participating_medium::run run = medium_.run_at(r, t, e.t1);
      const float sigma = run.sigma, t_end = run.t_end;
      if (!(sigma > 0.0f)) {
        t = t_end;
        continue;
      }
      const float len = std::min(settings_.optical_step / sigma, t_end - t);
      const float k_t = std::exp(-sigma * len);
      const float k_s = (1.0f - k_t) * scene_.albedo;
      const glm::vec3 x =
          r.o + (t + std::min(truncated_exp_sample(rng, 1.0f - k_t, sigma), len)) * r.d;
      const glm::vec4 u{rng.next_float(), rng.next_float(), rng.next_float(), rng.next_float()};
      const auto s = step_.begin(x, r.d, k_t, k_s, phase_, u);
      note(st, s);
      // the sun's share of k_s·L_i, at the step's point (x ∝ σ e^{-σ s} on the step)
      glm::vec3 sun(0.0f);
      if (lights_.sun() && k_s > 0.0f && bounce < settings_.max_bounces)
        sun = k_s * lights_.sun_event(x, -r.d, phase_, rng);
      steps.push_back({s, sun});
      if (s.scattered) {
        if (bounce < settings_.max_bounces)
          L = march_ray({x, s.direction()}, rng, rec, st, bounce + 1);
        break;
      }
      t += len;
    }
    for (std::size_t i = steps.size(); i-- > first;) {  // indices: the recursion may reallocate
      step_.record(steps[i].step, L, rec);
      L = step_.value(steps[i].step, L) + steps[i].sun;
    }
    steps.resize(first);
    return L;
  }

  // C: the ray control variate (smc::ray_estimator) on the medium segment. beta is the factor
  // of this segment's estimate in the pixel; trace_pdf the density its origin traced it with.
  template <typename Rec>
  glm::vec3 ray_cv(const ray& r, smc::pcg32& rng, Rec& rec, path_stats& st, int bounce, float beta,
                   const pixel_guide& guide, float trace_pdf) const {
    const extent e = trace_extent(r);
    return e.front * ray_cv(r, e, rng, rec, st, bounce, beta, guide, trace_pdf);
  }
  template <typename Rec>
  glm::vec3 ray_cv(const ray& r, const extent& e, smc::pcg32& rng, Rec& rec, path_stats& st,
                   int bounce, float beta, const pixel_guide& guide, float trace_pdf) const {
    auto next = [&](float scale) {
      return [&, scale](const ray& child, float pdf, float weight) {
        return below(child, rng, rec, st, bounce + 1, beta * scale * weight, guide, pdf);
      };
    };
    if (!e.medium) return exit_radiance(r, e, 1.0f, trace_pdf, rng, rec, st, bounce, next(1.0f));
    ++st.segments;
    const glm::vec2 u{rng.next_float(), rng.next_float()};
    const smc::ray_estimator<Strategy>& est = bounce == 0 ? ray_ : deep_;
    smc::lobe_table* table = *settings_.phase_aware ? &lobe_table_at(bounce) : nullptr;
    auto begin = [&](const auto& policy) {
      const auto& p = pieces(r, e);  // the medium's runs (voxels: exact, by 3D-DDA)
      return est.begin(r.o, r.d, e.t0, p.data(), std::uint32_t(p.size()), policy, u, phase_, table);
    };
    // efficiency: EARS below the camera segment; on it too unless camera_split fixes it
    const bool efficient = settings_.splitting == splitting_kind::efficiency &&
                           guide.variance > 0.0f &&
                           !(bounce == 0 && *settings_.camera_split != 1.0f);
    // s = camera_split·W on the camera segment; below it roulette on the residual (s = W)
    // within the weight window on β
    const auto seg =
        efficient
            ? begin(efficiency(beta, guide, bounce))
            : begin(bounce == 0 ? smc::weight_window{1.0f, *settings_.camera_split}
                                : smc::weight_window{
                                      beta, 1.0f, settings_.window_low / *settings_.camera_split,
                                      settings_.window_high / *settings_.camera_split});
    // the radiance behind the segment, weighted T in the base: a surface bounce there is
    // traced with probability T·ρ_max (the T·L_end term stays unbiased, analog in T)
    const float T = seg.transmittance;
    glm::vec3 result =
        !e.hit
            ? seg.base(e.back * scene_.background(r.d))
            : (T > 0.0f ? seg.base(exit_radiance(r, e, T, trace_pdf, rng, rec, st, bounce, next(T)))
                        : seg.base(glm::vec3(0.0f)));
    if (bounce >= settings_.max_bounces) return result;
    for (std::uint32_t j = 0; j < seg.continuations; ++j) {
      // one leaf lookup for the continuation and its light sample's MIS weight
      glm::vec3 direct(0.0f);
      typename smc::ray_estimator<Strategy>::continuation c;
      if constexpr (Strategy::uses_cache) {
        const auto d = est.distribution(seg, j, phase_, table);
        c = est.scatter(seg, j, d, next3(rng));
        direct = lights_.events(
            c.position(), -r.d, phase_, [&](const glm::vec3& w) { return d.pdf(w); }, rng);
      } else {
        c = est.scatter(seg, j, phase_, next3(rng));
        direct = lights_.events(
            c.position(), -r.d, phase_, [&](const glm::vec3& w) { return phase_.pdf(-r.d, w); },
            rng);
      }
      note(st, c.scatter);
      const glm::vec3 L = below({c.position(), c.direction()}, rng, rec, st, bounce + 1,
                                beta * c.weight(), guide, c.scatter.pdf);
      result += est.finish(c, L, rec) + direct * c.continuation_weight;
    }
    return result;
  }

  // The lobe table of the ray-cv segment at `bounce` (phase-aware): one per recursion depth and
  // thread, so a segment's table outlives the continuations below it and no frame holds one.
  static smc::lobe_table& lobe_table_at(int bounce) {
    thread_local std::deque<smc::lobe_table> tables;  // a deque: growing keeps references
    while (tables.size() <= std::size_t(bounce)) tables.emplace_back();
    return tables[std::size_t(bounce)];
  }

  // Whether a free-flight or surface vertex after `bounce` scattering events reads and records
  // the cache (settings.cache_bounces, resolved in the constructor).
  // Never deeper than kMaxRecursion: below it a path goes on as plain free flight, a loop.
  bool cache_at(int bounce) const {
    return bounce < *settings_.cache_bounces && bounce < kMaxRecursion;
  }

  // A ray below the path's first one, by settings.deep (resolved in the constructor).
  template <typename Rec>
  glm::vec3 below(const ray& r, smc::pcg32& rng, Rec& rec, path_stats& st, int bounce, float beta,
                  const pixel_guide& guide, float trace_pdf) const {
    if (*settings_.deep == estimator_kind::free_flight || bounce >= kMaxRecursion)
      return free_flight(r, rng, rec, st, bounce, trace_pdf);
    return ray_cv(r, rng, rec, st, bounce, beta, guide, trace_pdf);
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

  // Scattering events a path's recursion holds (cached vertices, ray-cv segments, ray-march
  // rays); deeper, plain free flight, which loops (method.md, "Deep media: bounded weights").
  static constexpr int kMaxRecursion = 256;

  const world& scene_;
  const cache_type& cache_;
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
