// How records reach the cache. An estimator's finish() hands each record to a recorder:
//   rec.template record<Order>(const vertex_record<Spectrum>&)   — a record to learn from;
//   rec.reject()                                                 — a record refused (counted).
// immediate_recorder is the paper's exact online behaviour: every record updates the cache at
// once and may refine it. It is single-threaded: no query may run concurrently.
#pragma once

#include "smc/radiance_cache.hpp"

#include <cstdint>

namespace smc {

// Everything finish() knows about one record: where, which direction was traced, the radiance
// it brought back, and the query's snapshot (leaf, shape, cell, g̃) so the record can skip the
// lookups when the leaf has not changed since.
template <typename Spectrum>
struct vertex_record {
  glm::vec3 position;
  glm::vec3 direction;
  Spectrum radiance;  // L
  Spectrum control;   // g̃(ω) in use at query time (0 for cv0)
  std::uint32_t leaf;
  grid_shape shape;
  std::uint32_t cell;
};

template <typename Spectrum = glm::vec3>
class immediate_recorder {
 public:
  explicit immediate_recorder(radiance_cache<Spectrum>& cache) : cache_(&cache) {}

  template <cv_order Order>
  void record(const vertex_record<Spectrum>& r) {
    cache_->template record_hinted<Order>(r.leaf, r.shape, r.cell, r.position, r.direction,
                                          r.radiance, r.control);
  }
  void reject() { cache_->count_rejected(); }

 private:
  radiance_cache<Spectrum>* cache_;
};

// A recorder that drops everything (e.g. to freeze a learned cache).
struct null_recorder {
  template <cv_order Order, typename R>
  void record(const R&) {}
  void reject() {}
};

}  // namespace smc
