// Demo: one leaf's directional cache learning a radiance field online while it estimates
// the in-scattered radiance L_i = ∫ L(ω) / 4π dω (isotropic phase function), as in §4.5.
// It compares plain Monte Carlo (uniform directions, no control variate: is0_cv0) with the
// paper's is1_cv2 (cache PDF + B-spline control variate), refining the cache by the mean
// counter criterion, and prints the cache statistics.
#include "smc/smc.hpp"

#include <glm/geometric.hpp>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <vector>

namespace {

// A sky-like field: a bright lobe plus a gradient, in linear RGB.
glm::vec3 field(const glm::vec3& w) {
  const glm::vec3 sun = glm::normalize(glm::vec3(0.4f, 0.2f, 0.9f));
  const float lobe = std::exp(20.0f * (glm::dot(w, sun) - 1.0f));
  return glm::vec3(4.0f, 3.0f, 2.0f) * lobe + glm::vec3(0.1f, 0.25f, 0.6f) * (0.5f + 0.5f * w.z);
}

// Exact ∫ field / 4π dω: the lobe integrates to (1 - e^{-2k}) / (2k), the gradient to 0.5.
glm::vec3 exact() {
  const float k = 20.0f;
  return glm::vec3(4.0f, 3.0f, 2.0f) * ((1.0f - std::exp(-2.0f * k)) / (2.0f * k)) +
         glm::vec3(0.1f, 0.25f, 0.6f) * 0.5f;
}

glm::vec3 uniform_sphere(glm::vec2 u) {
  const float z = 1.0f - 2.0f * u.x, r = std::sqrt(std::max(0.0f, 1.0f - z * z));
  return {r * std::cos(smc::two_pi * u.y), r * std::sin(smc::two_pi * u.y), z};
}

struct run_result {
  std::vector<double> sq_err_mc, sq_err_smc;  // squared error at N = 16, 64, ...
  smc::directional_cache<glm::vec3> cache;
};

// One independent run of both estimators over `samples` directions.
run_result run(std::uint64_t seed, int samples, double threshold, int max_refinements) {
  const glm::vec3 ref = exact();
  smc::pcg32 rng(seed, 7);
  run_result res{{}, {}, smc::directional_cache<glm::vec3>({2, 1})};
  auto& cache = res.cache;
  glm::dvec3 sum_mc(0.0), sum_smc(0.0);
  int refinements = 0;
  for (int n = 1; n <= samples; ++n) {
    // is0_cv0: uniform direction, weight 1 / pdf = 4π, integrand L / 4π.
    const glm::vec3 mc = field(uniform_sphere({rng.next_float(), rng.next_float()}));
    // is1_cv2: G + (f - g) / p from one snapshot, then the record (Fig. 2).
    const auto s = cache.sample({rng.next_float(), rng.next_float(), rng.next_float()});
    const glm::vec3 G = cache.mean();
    const glm::vec3 g = cache.cached_radiance(s.direction) * smc::inv_four_pi;
    const glm::vec3 L = field(s.direction);
    const glm::vec3 est = G + (L * smc::inv_four_pi - g) / s.pdf;
    cache.record(s.direction, L);
    // §4.3-4.4: refine on the mean counter, never while the PDF is still uniform
    if (refinements < max_refinements && !cache.uses_uniform_pdf() &&
        cache.mean_counter() >= threshold) {
      cache.refine();
      cache.divide_counters(32);
      ++refinements;
    }
    sum_mc += glm::dvec3(mc);
    sum_smc += glm::dvec3(est);
    if (n >= 16 && (n & (n - 1)) == 0 && __builtin_ctz(unsigned(n)) % 2 == 0) {
      const glm::dvec3 e_mc = sum_mc / double(n) - glm::dvec3(ref);
      const glm::dvec3 e_smc = sum_smc / double(n) - glm::dvec3(ref);
      res.sq_err_mc.push_back(glm::dot(e_mc, e_mc) / 3.0);
      res.sq_err_smc.push_back(glm::dot(e_smc, e_smc) / 3.0);
    }
  }
  return res;
}

}  // namespace

int main() {
  const int samples = 1 << 18, runs = 16;
  const double threshold = 64.0;  // refinement criterion T on the mean counter
  const int max_refinements = 5;  // 2x1 → 64x32 cells
  std::printf("Estimating L_i = integral of L/4pi over the sphere, %d independent runs\n", runs);
  std::printf("is0_cv0 = plain MC, is1_cv2 = SMC with one learning directional cache\n\n");
  const auto start = std::chrono::steady_clock::now();
  std::vector<run_result> results;
  for (int r = 0; r < runs; ++r)
    results.push_back(run(std::uint64_t(r + 1), samples, threshold, max_refinements));
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("%10s %12s %12s %8s\n", "N", "RMSE mc", "RMSE smc", "ratio");
  for (std::size_t i = 0; i < results[0].sq_err_mc.size(); ++i) {
    double mc = 0.0, smc_ = 0.0;
    for (const auto& r : results) {
      mc += r.sq_err_mc[i];
      smc_ += r.sq_err_smc[i];
    }
    mc = std::sqrt(mc / runs);
    smc_ = std::sqrt(smc_ / runs);
    std::printf("%10d %12.3e %12.3e %8.1f\n", 16 << (2 * i), mc, smc_, mc / smc_);
  }
  const auto& cache = results[0].cache;
  const glm::vec3 ref = exact(), G = cache.mean();
  std::printf("\nexact L_i         = (%.5f, %.5f, %.5f)\n", ref.x, ref.y, ref.z);
  std::printf("cache mean G      = (%.5f, %.5f, %.5f)  (run 1)\n", G.x, G.y, G.z);
  std::printf("cache             : %ux%u = %u cells, %zu bytes (%.1f B/cell), mean counter %.1f\n",
              cache.shape().width, cache.shape().height, cache.cells(), cache.bytes(),
              double(cache.bytes()) / cache.cells(), cache.mean_counter());
  std::printf("rejected records  : %llu\n",
              static_cast<unsigned long long>(cache.rejected_records()));
  std::printf("time              : %.3f s for %d x %d samples of each estimator\n", secs, runs,
              samples);
  return 0;
}
