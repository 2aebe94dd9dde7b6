// Uses the public headers the way a renderer would, and checks one estimate.
#include <smc/smc.hpp>

#include <cmath>
#include <cstdio>

int main() {
  smc::directional_cache<glm::vec3> cache({2, 1});
  smc::pcg32 rng(1, 1);
  double sum = 0.0;
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    const auto s = cache.sample({rng.next_float(), rng.next_float()});
    const glm::vec3 L(1.0f + s.direction.z);  // ∫ L/4π dω = 1
    const glm::vec3 g = cache.radiance(s.direction) * smc::inv_four_pi;
    const glm::vec3 est = cache.mean() + (L * smc::inv_four_pi - g) / s.pdf;
    cache.record(s.direction, L);
    if (!cache.uses_uniform_pdf() && cache.mean_counter() >= 64.0 && cache.cells() < 512) {
      cache.refine();
      cache.divide_counters(32);
    }
    sum += est.x;
  }
  const double mean = sum / n;
  std::printf("consumer: estimate %.4f (exact 1), %u cells\n", mean, cache.cells());
  return std::abs(mean - 1.0) <= 0.01 ? 0 : 1;
}
