// One record: the update side's only input (docs/method.md, "Records: the update side"). A renderer
// records every direction it traced from x, with the radiance L the trace brought back: one drawn
// from a vertex_distribution (whose sample carries a hint) or any other (a next-event direction).
#pragma once

#include "smc/bspline_grid.hpp"
#include "smc/spectrum.hpp"
#include "smc/vertex_policy.hpp"

#include <cstdint>
#include <optional>

namespace smc {

// What a query already knew about the record's place: the leaf (by octree node) and its shape
// then, ω's cell in it, and g̃(ω) of the strategy's order. The cache applies a hinted record
// without a lookup if the leaf has not changed shape since; otherwise it looks x up again.
template <typename Spectrum>
struct record_hint {
  std::uint32_t leaf = 0;
  grid_shape shape{};
  std::uint32_t cell = 0;
  Spectrum cached_radiance;  // g̃(ω) at query time (0 for cv0)
};

template <typename Spectrum>
struct cache_record {
  glm::vec3 position;
  glm::vec3 direction;  // the traced ω, unit
  Spectrum radiance;    // L
  std::optional<record_hint<Spectrum>> hint{};
  // mean over channels of the estimate's squared residual (splitting.hpp), if it made one
  std::optional<float> residual2{};
  // the estimate's terms for its leaf's vertex policy (vertex_policy.hpp), if it made one
  std::optional<policy_sample> policy{};
};

}  // namespace smc
