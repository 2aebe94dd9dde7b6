// The benchmarks' learned cache (bench_estimator.cpp, bench_python.cpp): a smooth RGB field
// recorded around the (-1, -1, -1) corner until the leaves there reach a given depth.
#pragma once

#include "smc/estimator.hpp"
#include "smc/random.hpp"
#include "smc/recorder.hpp"

namespace smc_bench {

inline glm::vec3 field(const glm::vec3& w) {
  return glm::vec3(1.0f + 0.5f * w.x, 0.6f + 0.3f * w.z * w.z, 0.3f);
}

// Points in the region [-1, -1 + 2^-d·2]^3·…: one depth-d leaf's box and its neighbours.
inline glm::vec3 region_point(smc::pcg32& rng, float size) {
  return glm::vec3(-1.0f) + size * glm::vec3(rng.next_float(), rng.next_float(), rng.next_float());
}

// A cache refined down to depth d around the (-1, -1, -1) corner; the vertex policy off (the
// strategy's own vertex) unless asked for.
inline smc::radiance_cache<glm::vec3> trained_cache(std::uint32_t depth, bool policy = false) {
  using namespace smc;
  radiance_cache_config c = radiance_cache_config::paper();  // no directional cap
  c.threshold = 4.0;
  c.max_depth = depth;
  c.policy.enabled = policy;
  radiance_cache<glm::vec3> cache(c);
  const inscatter_estimator<is1_cv2> est(cache);
  immediate_recorder<> rec(cache);
  const isotropic_phase iso;
  pcg32 rng(1, 1);
  const float size = 2.0f / float(1u << depth) * 2.0f;  // 2 × 2 × 2 leaves of depth d
  while (true) {
    for (int i = 0; i < 100000; ++i) {
      const auto s = est.begin(region_point(rng, size), {0, 0, 1}, iso,
                               {rng.next_float(), rng.next_float(), rng.next_float()});
      est.finish(s, field(s.direction()), rec);
    }
    const auto leaf = cache.leaf_at(glm::vec3(-1.0f) + 0.5f * size);
    if (cache.tree().depth(leaf) >= depth) break;
  }
  return cache;
}

}  // namespace smc_bench
