// Whether two radiance caches hold the same state: the same octree and, leaf by leaf, the same
// coefficients, PDF coefficients, counters, residual moments and vertex-policy choices, bit for bit
// (determinism tests: thread counts, wavefront against recursive).
#pragma once

#include "smc/radiance_cache.hpp"

namespace smc_test {

template <typename Spectrum>
bool same_cache(const smc::radiance_cache<Spectrum>& a, const smc::radiance_cache<Spectrum>& b) {
  if (a.stats().nodes != b.stats().nodes || a.stats().records != b.stats().records) return false;
  bool eq = true;
  a.tree().for_each_leaf([&](std::uint32_t n, const smc::directional_cache<Spectrum>& leaf) {
    const auto& o = b.leaf(n);
    if (!(o.shape() == leaf.shape())) {
      eq = false;
      return;
    }
    for (std::uint32_t k = 0; k < leaf.cells(); ++k)
      eq &= o.coefficient(k) == leaf.coefficient(k) &&
            o.pdf_coefficient(k) == leaf.pdf_coefficient(k) && o.counter(k) == leaf.counter(k);
    eq &= o.residual_second_moment() == leaf.residual_second_moment();
    eq &= o.policy().count() == leaf.policy().count() && o.choice().use == leaf.choice().use &&
          o.choice().beta == leaf.choice().beta;
  });
  return eq;
}

}  // namespace smc_test
