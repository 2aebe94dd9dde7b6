// What a radiance cache is configured with, and what it reports (radiance_cache.hpp).
#pragma once

#include "smc/bspline_grid.hpp"
#include "smc/octree.hpp"
#include "smc/vertex_policy.hpp"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>

namespace smc {

// The defaults are the fastest configuration measured at equal time (T = 128, spatial depth 4,
// directional resolution capped at 16 × 8: docs/results.md, "Equal time"); paper() is the
// paper's (T = 256, depth 8, the coupled 5D split at every depth).
struct radiance_cache_config {
  aabb bounds{glm::vec3(-1.0f), glm::vec3(1.0f)};
  // Refinement criterion T on a leaf's mean record counter (§4.4). The paper used 256 and
  // 512; lower adapts faster but risks refining under-populated caches (still unbiased).
  double threshold = 128.0;
  // Octree depth bound; a leaf at depth d holds 2·4^min(d, max_directional_depth) cells.
  std::uint32_t max_depth = 4;
  // Beyond the paper: the depth after which a split is spatial only (the copies keep their
  // directional resolution and counters are divided by 8 = 2^3 instead of 32 = 2^5); 12 keeps
  // the paper's coupled 5D split at every depth (method.md, "Refinement").
  std::uint32_t max_directional_depth = 3;

  // The paper's resolution (§4.4, Table 1) within the given bounds.
  static radiance_cache_config paper(const aabb& b = {glm::vec3(-1.0f), glm::vec3(1.0f)}) {
    radiance_cache_config c;
    c.bounds = b;
    c.threshold = 256.0;
    c.max_depth = 8;
    c.max_directional_depth = 12;
    return c;
  }

  // The directional resolution of a leaf at octree depth d.
  grid_shape shape_at(std::uint32_t d) const {
    const std::uint32_t e = d < max_directional_depth ? d : max_directional_depth;
    return {2u << e, 1u << e};
  }
  // Bound on the bytes of all allocations behind the cache (stats().bytes).
  std::size_t memory_budget = std::size_t(1) << 30;
  // Beyond the paper: the query snapshot also projects every leaf onto spherical harmonics of
  // degree ≤ 3, which the harmonic (phase-aware) control variate reads (docs/method.md,
  // "Anisotropy: the harmonic control variate"). O(cells) per leaf at each stage boundary, and
  // per record with immediate learning; 16 spectra per leaf, 3 per node and the tables of the
  // cell integrals (≤ 512 KB per shape) more, all in the memory budget. Derived state: not
  // saved with the cache (radiance_cache::set_harmonics turns them on after loading).
  bool harmonics = false;
  // Beyond the paper: how each leaf's in-scatter vertices use it, learned per leaf
  // (vertex_policy.hpp; docs/method.md, "The vertex policy"); saved with the cache, with each
  // leaf's moments and choice.
  vertex_policy_config policy{};

  // Throws std::invalid_argument with a message naming the bad field.
  void validate() const {
    std::ostringstream err;
    if (!bounds.valid()) err << "bounds must be finite with lower < upper on every axis; ";
    if (!(threshold >= 1.0) || !std::isfinite(threshold))
      err << "threshold must be finite and >= 1 (got " << threshold << "); ";
    if (max_depth > 12)
      err << "max_depth must be <= 12 (2·4^12 = 33M cells per leaf; got " << max_depth << "); ";
    if (max_directional_depth > 12)
      err << "max_directional_depth must be <= 12 (got " << max_directional_depth << "); ";
    if (memory_budget == 0) err << "memory_budget must be > 0; ";
    try {
      policy.validate();
    } catch (const std::invalid_argument& e) {
      err << e.what() << "; ";
    }
    const std::string msg = err.str();
    if (!msg.empty()) throw std::invalid_argument("smc::radiance_cache_config: " + msg);
  }
};

// The paper's Table 1 columns, plus the counters of refused and rejected work.
struct radiance_cache_stats {
  std::uint32_t depth = 0;             // deepest leaf
  std::size_t nodes = 0;               // octree nodes
  std::size_t leaves = 0;              // directional caches
  std::uint64_t cells = 0;             // Σ cells over all leaves
  std::size_t bytes = 0;               // all allocations, from their real sizes
  std::uint64_t records = 0;           // accepted records
  std::uint64_t splits = 0;            // refinements carried out
  std::uint64_t refused_depth = 0;     // refinements refused by max_depth
  std::uint64_t refused_budget = 0;    // refinements refused by memory_budget
  std::uint64_t rejected_records = 0;  // non-finite radiance (begin_phase's too), bad ω or x,
                                       // staged records of no begun path or without a hint
                                       // (recorder.hpp)
  std::uint64_t stale_records = 0;     // staged records whose leaf had split since (recorder.hpp)
  std::uint64_t outside_points = 0;    // positions clamped into the bounds (queries and records)
  std::uint64_t stages = 0;            // finish_stage() calls (stage boundaries)
};

}  // namespace smc
