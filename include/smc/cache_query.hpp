// The query side of a radiance cache (docs/method.md, "Records: the update side"): what the
// estimators read — the snapshot, the octree's nodes along a ray, the count of points outside
// the bounds — and nothing that changes the cache. A handle: valid while its cache lives and is
// not moved; const and lock-free, so any number of threads query through it during a stage.
#pragma once

#include "smc/radiance_cache.hpp"

#include <cstdint>
#include <utility>

namespace smc {

template <typename Spectrum>
class cache_query {
 public:
  // From a cache (implicit: an estimator is built from the cache it reads).
  cache_query(const radiance_cache<Spectrum>& cache)  // NOLINT(google-explicit-constructor)
      : snapshot_(&cache.snapshot()), tree_(&cache.tree()), config_(&cache.config()) {}
  cache_query(const radiance_cache<Spectrum>&&) = delete;  // dangles

  const cache_snapshot<Spectrum>& snapshot() const { return *snapshot_; }
  // The cache's vertex policy settings (its leaves' choices are in the snapshot).
  const vertex_policy_config& policy() const { return config_->policy; }
  // The leaf at x, located once (x outside the bounds is clamped into them and counted).
  leaf_view<Spectrum> view(const glm::vec3& x) const {
    tree_->count_if_outside(x);
    return snapshot_->view_at(x);
  }
  // Counts x among stats().outside_points if it is outside the bounds; true if it was.
  bool count_if_outside(const glm::vec3& x) const { return tree_->count_if_outside(x); }
  // f(t_in, t_out, node) for the nodes at `level` (or the shallower leaves) the segment
  // o + t·d, t ∈ [t0, t1], crosses, in order.
  template <typename F>
  void for_each_node_along(const glm::vec3& o, const glm::vec3& d, float t0, float t1,
                           std::uint32_t level, F&& f) const {
    tree_->for_each_node_along(o, d, t0, t1, level, std::forward<F>(f));
  }

 private:
  const cache_snapshot<Spectrum>* snapshot_;
  const typename radiance_cache<Spectrum>::tree_type* tree_;
  const radiance_cache_config* config_;
};

}  // namespace smc
