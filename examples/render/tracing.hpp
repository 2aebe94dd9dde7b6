// Tracing one ray through a scene (scene.hpp), shared by the unidirectional integrator
// (integrator.hpp) and bidirectional path tracing (bdpt.hpp): where the ray leaves the medium,
// free-flight distances, and transmittance along a segment.
#pragma once

#include "scene.hpp"

#include <smc/random.hpp>
#include <smc/vertex_policy.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace render {

// Where a ray leaves the medium: its closest opaque surface (if any), the medium part before
// it, and the thin panes it crosses before the medium (front) and after it (back).
struct extent {
  bool hit = false;
  surface_hit surface;
  bool medium = false;  // [t0, t1] is the medium segment, ending at the surface if it is nearer
  float t0 = 0.0f, t1 = 0.0f;
  glm::vec3 front{1.0f}, back{1.0f};
};

inline extent trace_extent(const world& scene, const ray& r) {
  extent e;
  e.medium = scene.clip(r, e.t0, e.t1);
  e.hit = scene.intersect(r, e.surface, e.front, e.back,
                          e.medium ? 0.5f * (e.t0 + e.t1) : std::numeric_limits<float>::max());
  if (e.hit && e.medium) {
    e.t1 = std::min(e.t1, e.surface.t);
    e.medium = e.t0 < e.t1;
  }
  return e;
}

// The free-flight distance along r from e.t0 (participating_medium::sample_collision).
inline float sample_collision(const world& scene, const ray& r, const extent& e, smc::pcg32& rng) {
  return scene.medium().sample_collision(r, e.t0, e.t1, rng);
}

// e^{-∫σ_t} over the part [t0, t1] of r inside the medium (exact: voxel runs are summed).
inline float exact_transmittance(const world& scene, const ray& r, float t0, float t1) {
  if (!(t1 > t0)) return 1.0f;
  return scene.medium().exact_transmittance(r, t0, t1);
}

// The transmittance of r.o + [0, dist]·r.d through the medium: exact in a homogeneous one, in
// a voxel one its ratio-tracking estimate (unbiased). Surfaces are not looked at.
inline float transmittance(const world& scene, const ray& r, float dist, smc::pcg32& rng) {
  float t0, t1;
  if (!scene.clip(r, t0, t1)) return 1.0f;
  t1 = std::min(t1, dist);
  if (!(t1 > t0)) return 1.0f;
  return scene.medium().transmittance(r, t0, t1, rng);
}

// The same, exact (voxel runs summed): for MIS weights, which must not be random.
inline float exact_transmittance(const world& scene, const ray& r, float dist) {
  float t0, t1;
  if (!scene.clip(r, t0, t1)) return 1.0f;
  return exact_transmittance(scene, r, t0, std::min(t1, dist));
}

// Per-thread counters, merged after each pass.
struct path_stats {
  std::uint64_t paths = 0;
  std::uint64_t vertices = 0;  // estimator queries (collisions, steps, forced scatterings)
  std::uint64_t segments = 0;  // ray-cv: segments estimated (camera rays included)
  float max_weight = 0.0f;     // largest Φ/p seen (the importance weight vs. the phase function)
  // in-scatter vertices by scattering events before them (the last row: that many or more) and
  // by what they did: the vertex policy's cache, lobe sampling, plain, blend (smc::vertex_use),
  // and plain MC where the settings read no cache
  static constexpr int bounce_rows = 4;
  enum use_column { use_cache, use_lobe, use_plain, use_blend, use_none, use_columns };
  std::uint64_t uses[bounce_rows][use_columns] = {};
  void merge(const path_stats& o) {
    paths += o.paths;
    vertices += o.vertices;
    segments += o.segments;
    max_weight = std::max(max_weight, o.max_weight);
    for (int b = 0; b < bounce_rows; ++b)
      for (int u = 0; u < use_columns; ++u) uses[b][u] += o.uses[b][u];
  }
  // One in-scatter vertex after `bounce` scattering events.
  template <typename Sample>
  void count_use(const Sample& s, int bounce) {
    const int row = bounce < bounce_rows - 1 ? bounce : bounce_rows - 1;
    const int col = s.use == smc::vertex_use::plain           ? use_plain
                    : !s.reads_cache()                        ? use_none
                    : s.use == smc::vertex_use::lobe_sampling ? use_lobe
                    : s.use == smc::vertex_use::blend         ? use_blend
                                                              : use_cache;
    ++uses[row < 0 ? 0 : row][col];
  }
};

// Three uniform numbers in a fixed order (an estimator's u; function arguments would leave
// the order of the draws unspecified). The wavefront tests draw them the same way.
inline glm::vec3 next3(smc::pcg32& rng) {
  const float a = rng.next_float(), b = rng.next_float();
  return {a, b, rng.next_float()};
}

// New rays leave a surface this far along its normal (the scenes are of unit scale).
inline constexpr float kSurfaceOffset = 1e-4f;

inline float max_component(const glm::vec3& v) { return std::max(v.x, std::max(v.y, v.z)); }

}  // namespace render
