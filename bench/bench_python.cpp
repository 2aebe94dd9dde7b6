// The Python module's overhead (docs/python.md, "Cost"): batched begin + finish of 10^5
// in-scatter vertices from Python (smc.InscatterEstimator, one call each) against the same
// C++ loop, in one process and one run. Both read the same cache (learned here, loaded by
// Python from its file; smc-bench-estimator's), the same inputs (smc.uniform's pcg32 streams) and
// the same radiance, record into a staged recorder (one path per vertex) and clear it; their
// estimates are compared bit for bit before timing.
//
//   build/release/bench/smc-bench-python --benchmark_out=py.json --benchmark_out_format=json
#include "smc/smc.hpp"

#include "trained_cache.hpp"

#include <benchmark/benchmark.h>
#include <pybind11/embed.h>
#include <pybind11/numpy.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace py = pybind11;

namespace {

using smc_bench::field;

constexpr std::size_t n = 100000;   // vertices per call
constexpr std::uint32_t depth = 4;  // 512-cell leaves, as smc-bench-estimator's staged vertex

// n rows of 3 numbers from pcg32(seed, stream) in C order (smc.uniform).
std::vector<glm::vec3> uniform3(std::uint64_t seed, std::uint64_t stream) {
  smc::pcg32 rng(seed, stream);
  std::vector<glm::vec3> u(n);
  for (auto& v : u)
    for (int c = 0; c < 3; ++c) v[c] = rng.next_float();
  return u;
}

struct fixture {
  smc::radiance_cache<glm::vec3> cache = smc_bench::trained_cache(depth);
  std::vector<glm::vec3> x, wo, u, L;
  std::vector<glm::vec3> cpp_estimates;
  std::string path = (std::filesystem::temp_directory_path() / "smc-bench-python.smc").string();
  double cpp_ns = 0, python_ns = 0;  // per vertex, the last run of each

  fixture() {
    const float size = 4.0f / float(1u << depth);
    x = uniform3(2, 0);
    for (auto& p : x) p = glm::vec3(-1.0f) + size * p;
    wo = uniform3(2, 1);
    for (auto& w : wo) w = smc::st_to_direction({w.x, w.y});
    u = uniform3(2, 2);
    std::ofstream out(path, std::ios::binary);
    smc::save(cache, out);
  }
};

fixture& shared() {
  static fixture f;
  return f;
}

// One call's worth of the C++ loop; its estimates into `out`.
void cpp_batch(fixture& f, const smc::inscatter_estimator<smc::is1_cv2>& est,
               std::vector<smc::staged_recorder<glm::vec3>>& rec, std::vector<glm::vec3>& out,
               std::uint64_t& key) {
  const smc::henyey_greenstein phase(0.3f);
  for (std::size_t i = 0; i < n; ++i) {
    const auto s = est.begin(f.x[i], f.wo[i], phase, f.u[i]);
    rec[0].begin_path(key++);
    out[i] = est.finish(s, f.L[i], rec[0]);
  }
  rec[0].clear();
}

void BM_cpp_loop(benchmark::State& state) {
  fixture& f = shared();
  const smc::inscatter_estimator<smc::is1_cv2> est(f.cache);
  std::vector<smc::staged_recorder<glm::vec3>> rec(1, smc::staged_recorder<glm::vec3>(f.cache));
  std::vector<glm::vec3> out(n);
  std::uint64_t key = std::uint64_t(1) << 63;
  double seconds = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    cpp_batch(f, est, rec, out, key);
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(out.data());
  }
  f.cpp_ns = seconds * 1e9 / double(state.iterations() * n);
  state.SetItemsProcessed(state.iterations() * std::int64_t(n));
  state.counters["ns_per_vertex"] = f.cpp_ns;
}

void BM_python_batch(benchmark::State& state) {
  fixture& f = shared();
  py::module_ np = py::module_::import("numpy");
  py::dict scope;
  scope["path"] = f.path;
  auto array = [&](const std::vector<glm::vec3>& v) {
    py::array_t<float> a({py::ssize_t(n), py::ssize_t(3)});
    std::memcpy(a.mutable_data(), v.data(), n * sizeof(glm::vec3));
    return a;
  };
  scope["x"] = array(f.x);
  scope["wo"] = array(f.wo);
  scope["u"] = array(f.u);
  scope["L"] = array(f.L);
  py::exec(R"(
import smc
cache = smc.RadianceCache.load(path)
est = smc.InscatterEstimator(cache, "is1_cv2")
phase = smc.Phase.henyey_greenstein(0.3)
rec = smc.StagedRecorder(cache)
def call():
    b = est.begin(x, wo, phase, u)
    out = est.finish(b, L, rec)
    rec.clear()
    return out
)",
           scope);
  py::object call = scope["call"];
  // the same numbers as the C++ loop, before the timing
  const py::array_t<float> first = call();
  if (std::memcmp(first.data(), f.cpp_estimates.data(), n * sizeof(glm::vec3)) != 0) {
    state.SkipWithError("the Python estimates differ from the C++ ones");
    return;
  }
  double seconds = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    py::object out = call();
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(out.ptr());
  }
  f.python_ns = seconds * 1e9 / double(state.iterations() * n);
  state.SetItemsProcessed(state.iterations() * std::int64_t(n));
  state.counters["ns_per_vertex"] = f.python_ns;
  if (f.cpp_ns > 0) state.counters["python_over_cpp"] = f.python_ns / f.cpp_ns;
}

BENCHMARK(BM_cpp_loop)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_python_batch)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  py::scoped_interpreter python;
  py::module_::import("sys").attr("path").attr("insert")(0, SMC_PYTHON_MODULE_DIR);
  {
    // the radiance each vertex traces, and the C++ estimates the Python ones must equal
    fixture& f = shared();
    const smc::inscatter_estimator<smc::is1_cv2> est(f.cache);
    const smc::henyey_greenstein phase(0.3f);
    f.L.resize(n);
    for (std::size_t i = 0; i < n; ++i)
      f.L[i] = field(est.begin(f.x[i], f.wo[i], phase, f.u[i]).direction());
    std::vector<smc::staged_recorder<glm::vec3>> rec(1, smc::staged_recorder<glm::vec3>(f.cache));
    f.cpp_estimates.resize(n);
    std::uint64_t key = std::uint64_t(1) << 63;
    cpp_batch(f, est, rec, f.cpp_estimates, key);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  const fixture& f = shared();
  if (f.cpp_ns > 0 && f.python_ns > 0)
    std::printf("per vertex: C++ %.1f ns, Python %.1f ns, ratio %.3f (target <= 1.5)\n", f.cpp_ns,
                f.python_ns, f.python_ns / f.cpp_ns);
  std::remove(f.path.c_str());
  return 0;
}
