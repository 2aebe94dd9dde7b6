// Uses the public headers the way a renderer would: the 5D cache, the is1_cv2 in-scatter
// estimator with immediate learning, and checks one estimate.
#include <smc/smc.hpp>

#include <cmath>
#include <cstdio>

int main() {
  smc::radiance_cache_config config;  // bounds [-1, 1]^3, T = 128
  config.threshold = 64.0;
  smc::radiance_cache<glm::vec3> cache(config);
  const smc::inscatter_estimator<smc::is1_cv2> estimator(cache);
  smc::immediate_recorder<> recorder(cache);
  const smc::henyey_greenstein phase(0.2f);
  smc::pcg32 rng(1, 1);
  double sum = 0.0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const glm::vec3 x(rng.next_float() - 0.5f, rng.next_float() - 0.5f, 0.0f);
    const auto s = estimator.begin(x, {0, 0, 1}, phase,
                                   {rng.next_float(), rng.next_float(), rng.next_float()});
    const glm::vec3 L(2.0f * rng.next_float());  // a constant field with noise: ∫ L Φ = 1
    sum += double(estimator.finish(s, L, recorder).x);
  }
  const double mean = sum / n;
  const auto stats = cache.stats();
  std::printf("consumer: estimate %.4f (exact 1), %zu leaves, %llu cells\n", mean, stats.leaves,
              static_cast<unsigned long long>(stats.cells));
  return std::abs(mean - 1.0) <= 0.01 ? 0 : 1;
}
