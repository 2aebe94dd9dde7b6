// Staged learning from a renderer's own thread pool (the README's sample): during a stage the
// cache is read-only and every thread queries it without locks, buffering its records; at the
// stage boundary merge_stage() applies them in key order, so the result is the same for any
// number of threads. Here the "renderer" estimates the in-scattered radiance at random points
// of a unit fog box lit by a sky gradient (one bounce, no tracing), with 1 and then 2 threads.
#include <smc/smc.hpp>

#include <cstdio>
#include <thread>
#include <vector>

namespace {

glm::vec3 sky(const glm::vec3& w) {
  return glm::vec3(0.1f, 0.25f, 0.6f) + glm::vec3(0.9f, 0.6f, 0.0f) * (0.5f + 0.5f * w.y);
}

// Renders `stages` stages of `paths` paths on `threads` threads; returns the mean estimate.
double render(unsigned threads, int stages, int paths) {
  smc::radiance_cache_config config;  // bounds [-1, 1]^3
  config.threshold = 64.0;
  smc::radiance_cache<glm::vec3> cache(config);
  const smc::inscatter_estimator<smc::is1_cv2> estimator(cache, 0.1f);
  const smc::isotropic_phase phase;
  std::vector<smc::staged_recorder<glm::vec3>> recorders(threads);  // one per thread
  double sum = 0.0;
  for (int stage = 0; stage < stages; ++stage) {
    std::vector<double> value(static_cast<std::size_t>(paths), 0.0);
    std::vector<std::thread> pool;
    for (unsigned t = 0; t < threads; ++t)
      pool.emplace_back([&, t] {
        for (int p = int(t); p < paths; p += int(threads)) {  // any split of the work
          const std::uint64_t key = std::uint64_t(stage) * std::uint64_t(paths) + std::uint64_t(p);
          smc::pcg32 rng(key, 1);        // numbers per path, not per thread
          recorders[t].begin_path(key);  // the merge order
          const glm::vec3 x(2 * rng.next_float() - 1, 2 * rng.next_float() - 1,
                            2 * rng.next_float() - 1);
          auto s = estimator.begin(x, {0, 0, 1}, phase,
                                   {rng.next_float(), rng.next_float(), rng.next_float()});
          const glm::vec3 L = sky(s.direction());  // the renderer's trace
          value[std::size_t(p)] = double(estimator.finish(s, L, recorders[t]).y);
        }
      });
    for (auto& th : pool) th.join();
    smc::merge_stage(cache, recorders, threads);  // the stage boundary
    for (double v : value) sum += v;  // in path order: the same sum for any thread count
  }
  const auto st = cache.stats();
  std::printf("%u thread(s): mean %.9f, %zu leaves, %llu cells\n", threads,
              sum / (double(stages) * paths), st.leaves, static_cast<unsigned long long>(st.cells));
  return sum;
}

}  // namespace

int main() {
  const double one = render(1, 16, 20000), two = render(2, 16, 20000);
  std::printf("identical: %s (exact value 0.55)\n", one == two ? "yes" : "no");
  return one == two ? 0 : 1;
}
