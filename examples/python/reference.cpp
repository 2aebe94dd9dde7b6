// smc-python-reference: the C++ side of the Python module's bit-identity test
// (tests/test_against_cpp.py). It learns a cache in staged batches exactly as the test does
// from Python: the same pcg32 streams, the same field, the same estimator calls, and writes the
// last stage's estimates (raw float32, C order) and the learned cache (smc::save).
//
//   smc-python-reference inscatter|step STRATEGY isotropic|hg SEED OUT_PREFIX
#include <smc/smc.hpp>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

namespace {

constexpr std::size_t vertices = 4000;  // per stage
constexpr std::uint32_t stages = 5;

// n rows of `width` numbers from pcg32(seed, stream) in C order (smc.uniform).
std::vector<float> uniform(std::size_t n, std::size_t width, std::uint64_t seed,
                           std::uint64_t stream) {
  smc::pcg32 rng(seed, stream);
  std::vector<float> u(n * width);
  for (float& v : u) v = rng.next_float();
  return u;
}
glm::vec3 row3(const std::vector<float>& a, std::size_t i) {
  return {a[3 * i], a[3 * i + 1], a[3 * i + 2]};
}
// The test's radiance field, in the test's float operations: v = w_z + 1.5, L = (v, 2v, 3v).
glm::vec3 field(const glm::vec3& w) {
  const float v = w.z + 1.5f;
  return {v, 2.0f * v, 3.0f * v};
}

smc::radiance_cache_config config() {
  smc::radiance_cache_config c;
  c.threshold = 32.0;  // splits within the test's few stages
  return c;
}

template <typename Strategy, typename Phase>
std::vector<float> run(const std::string& mode, const Phase& phase, std::uint64_t seed,
                       smc::radiance_cache<glm::vec3>& cache) {
  std::vector<float> out(3 * vertices);
  std::vector<smc::staged_recorder<glm::vec3>> rec(1, smc::staged_recorder<glm::vec3>(cache));
  // StagedRecorder's automatic keys: one path per vertex, numbered from 2^63
  std::uint64_t key = std::uint64_t(1) << 63;
  for (std::uint32_t s = 0; s < stages; ++s) {
    const std::vector<float> x = uniform(vertices, 3, seed, 3 * s);
    const std::vector<float> a = uniform(vertices, mode == "step" ? 3 : 2, seed, 3 * s + 1);
    const std::vector<float> u = uniform(vertices, mode == "step" ? 4 : 3, seed, 3 * s + 2);
    for (std::size_t i = 0; i < vertices; ++i) {
      const glm::vec3 p = row3(x, i) * 2.0f - 1.0f;
      rec[0].begin_path(key++);
      glm::vec3 L;
      if (mode == "step") {
        const smc::step_estimator<Strategy> est(cache);
        const glm::vec3 dir = smc::st_to_direction({a[3 * i], a[3 * i + 1]});
        const float k_t = a[3 * i + 2], k_s = (1.0f - k_t) * 0.8f;
        const auto b = est.begin(p, dir, k_t, k_s, phase,
                                 {u[4 * i], u[4 * i + 1], u[4 * i + 2], u[4 * i + 3]});
        L = est.finish(b, field(b.direction()), rec[0]);
      } else {
        const smc::inscatter_estimator<Strategy> est(cache);
        const glm::vec3 wo = smc::st_to_direction({a[2 * i], a[2 * i + 1]});
        const auto b = est.begin(p, wo, phase, row3(u, i));
        L = est.finish(b, field(b.direction()), rec[0]);
      }
      out[3 * i] = L.x;
      out[3 * i + 1] = L.y;
      out[3 * i + 2] = L.z;
    }
    smc::merge_stage(cache, rec);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 6) {
    std::fprintf(stderr, "usage: %s inscatter|step STRATEGY isotropic|hg SEED OUT_PREFIX\n",
                 argv[0]);
    return 2;
  }
  const std::string mode = argv[1], phase = argv[3], prefix = argv[5];
  const std::uint64_t seed = std::strtoull(argv[4], nullptr, 10);
  smc::radiance_cache<glm::vec3> cache(config());
  std::vector<float> est;
  const bool known = smc::dispatch_strategy(argv[2], [&](auto s) {
    using S = decltype(s);
    if (phase == "hg")
      est = run<S>(mode, smc::henyey_greenstein(0.5f), seed, cache);
    else
      est = run<S>(mode, smc::isotropic_phase{}, seed, cache);
  });
  if (!known || (mode != "inscatter" && mode != "step")) {
    std::fprintf(stderr, "unknown mode or strategy\n");
    return 2;
  }
  std::ofstream e(prefix + ".est", std::ios::binary);
  e.write(reinterpret_cast<const char*>(est.data()), std::streamsize(est.size() * sizeof(float)));
  std::ofstream c(prefix + ".smc", std::ios::binary);
  smc::save(cache, c);
  return e && c ? 0 : 1;
}
