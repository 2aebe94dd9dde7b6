// Benchmarks of one leaf's directional cache: sample, pdf, radiance,
// record and refine for N = 2 ... 2^17 cells, the partial-sum tree against a linear CDF scan
// (the naive resampling the paper argues against), bucket sizes, float vs double storage, and
// reusing the query's g̃ for the record.
//
//   build/release/bench/smc-bench-directional --benchmark_out=bench.json
//   --benchmark_out_format=json
#include "smc/directional_cache.hpp"
#include "smc/random.hpp"

#include <benchmark/benchmark.h>

#include <glm/geometric.hpp>

#include <cmath>
#include <vector>

namespace {

using namespace smc;

// N = 2·4^d cells: W = 2^(d+1), H = 2^d (the shapes refinement produces).
grid_shape shape_for(std::int64_t n) {
  std::uint32_t w = 2, h = 1;
  while (std::int64_t(w) * h < n) {
    w *= 2;
    h *= 2;
  }
  return {w, h};
}

constexpr std::size_t kInputs = 1 << 12;

struct inputs {
  std::vector<glm::vec3> u;
  std::vector<glm::vec3> w;
  std::vector<glm::vec3> L;
  explicit inputs(std::uint64_t seed) {
    pcg32 rng(seed, 99);
    for (std::size_t i = 0; i < kInputs; ++i) {
      u.push_back({rng.next_float(), rng.next_float(), rng.next_float()});
      const glm::vec3 d = st_to_direction({rng.next_float(), rng.next_float()});
      w.push_back(d);
      L.push_back(glm::vec3(1.0f + d.x, 0.5f + 0.5f * d.y, 2.0f * rng.next_float()));
    }
  }
};

const inputs& shared_inputs() {
  static const inputs in(1);
  return in;
}

// A cache of n cells that has learned a smooth field with a lobe (all q > 0, uneven).
template <typename Spectrum>
directional_cache<Spectrum> learned_cache(std::int64_t n) {
  directional_cache<Spectrum> cache(shape_for(n));
  pcg32 rng(5, 5);
  const glm::vec3 mu = glm::normalize(glm::vec3(0.2f, 0.4f, 0.9f));
  for (std::uint32_t k = 0; k < cache.cells(); ++k) {
    const glm::vec3 d = st_to_direction(sample_cell_st(k, cache.shape(), {0.5f, 0.5f}));
    const float v = 0.05f + std::exp(10.0f * (glm::dot(d, mu) - 1.0f));
    for (int r = 0; r < 2; ++r)
      cache.record(d, Spectrum(scalar_of<Spectrum>(v * (0.5f + rng.next_float()))));
  }
  return cache;
}

void cell_args(benchmark::internal::Benchmark* b) {
  for (std::int64_t n = 2; n <= (1 << 17); n *= 4) b->Arg(n);
}

template <typename Spectrum>
void BM_sample(benchmark::State& state) {
  const auto cache = learned_cache<Spectrum>(state.range(0));
  const auto& in = shared_inputs();
  std::size_t i = 0;
  for (auto _ : state) {
    const auto s = cache.sample(in.u[i++ & (kInputs - 1)]);
    benchmark::DoNotOptimize(s);
  }
  state.counters["cells"] = double(cache.cells());
}

void BM_pdf(benchmark::State& state) {
  const auto cache = learned_cache<glm::vec3>(state.range(0));
  const auto& in = shared_inputs();
  std::size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(cache.pdf(in.w[i++ & (kInputs - 1)]));
}

template <cv_order Order>
void BM_radiance(benchmark::State& state) {
  const auto cache = learned_cache<glm::vec3>(state.range(0));
  const auto& in = shared_inputs();
  std::size_t i = 0;
  for (auto _ : state)
    benchmark::DoNotOptimize(cache.template cached_radiance<Order>(in.w[i++ & (kInputs - 1)]));
}

template <cv_order Order>
void BM_record(benchmark::State& state) {
  auto cache = learned_cache<glm::vec3>(state.range(0));
  const auto& in = shared_inputs();
  std::size_t i = 0;
  for (auto _ : state) {
    const std::size_t j = i++ & (kInputs - 1);
    benchmark::DoNotOptimize(cache.template record<Order>(in.w[j], in.L[j]));
  }
}

// The per-vertex pair of the in-scatter estimator: sample (with G and g̃ as Fig. 2 needs them)
// then record. reuse_g: hand the query's g̃ to the record instead of evaluating it again.
template <typename Spectrum, bool reuse_g>
void BM_sample_record(benchmark::State& state) {
  auto cache = learned_cache<Spectrum>(state.range(0));
  const auto& in = shared_inputs();
  std::size_t i = 0;
  for (auto _ : state) {
    const std::size_t j = i++ & (kInputs - 1);
    const auto s = cache.sample(in.u[j]);
    const Spectrum G = cache.mean();
    const Spectrum g =
        reuse_g ? cache.cached_radiance_at(s.st) : cache.cached_radiance(s.direction);
    benchmark::DoNotOptimize(G);
    const Spectrum L = Spectrum(scalar_of<Spectrum>(in.L[j].x));
    if constexpr (reuse_g)
      cache.record_in_cell(s.cell, L, g);
    else
      cache.record(s.direction, L);
  }
  state.counters["cells"] = double(cache.cells());
}

void BM_refine(benchmark::State& state) {
  const auto cache = learned_cache<glm::vec3>(state.range(0));
  for (auto _ : state) {
    auto copy = cache;
    copy.refine();
    copy.divide_counters(32);
    benchmark::DoNotOptimize(copy.cells());
  }
  state.counters["cells"] = double(cache.cells());
}

// Partial-sum tree alone, by bucket size, against a linear CDF scan.
template <typename T, std::uint32_t K, std::uint32_t B>
void BM_tree_sample(benchmark::State& state) {
  const auto n = std::uint32_t(state.range(0));
  partial_sum_tree<T, K, B> tree(n);
  pcg32 rng(3, 3);
  for (std::uint32_t k = 0; k < n; ++k) tree.set(k, T(0.01f + rng.next_float()));
  const auto& in = shared_inputs();
  std::size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(tree.sample(T(in.u[i++ & (kInputs - 1)].x)));
  state.counters["bytes/leaf"] = double(tree.bytes()) / n;
}

template <typename T, std::uint32_t K, std::uint32_t B>
void BM_tree_set(benchmark::State& state) {
  const auto n = std::uint32_t(state.range(0));
  partial_sum_tree<T, K, B> tree(n);
  const auto& in = shared_inputs();
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& u = in.u[i++ & (kInputs - 1)];
    tree.set(std::uint32_t(u.x * float(n - 1)), T(u.y));
  }
  benchmark::DoNotOptimize(tree.total());
}

void BM_linear_cdf_scan(benchmark::State& state) {
  const auto n = std::uint32_t(state.range(0));
  std::vector<float> q(n);
  pcg32 rng(3, 3);
  for (auto& v : q) v = 0.01f + rng.next_float();
  float total = 0.0f;
  for (float v : q) total += v;
  const auto& in = shared_inputs();
  std::size_t i = 0;
  for (auto _ : state) {
    // the naive resampling: walk the cumulative sum until it passes u·total
    const float x = in.u[i++ & (kInputs - 1)].x * total;
    float acc = 0.0f;
    std::uint32_t k = 0;
    while (k + 1 < n && (acc += q[k]) <= x) ++k;
    benchmark::DoNotOptimize(k);
  }
}

}  // namespace

BENCHMARK_TEMPLATE(BM_sample, glm::vec3)->Apply(cell_args);
BENCHMARK(BM_pdf)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_radiance, cv_order::linear)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_radiance, cv_order::constant)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_record, cv_order::linear)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_record, cv_order::none)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_sample_record, glm::vec3, false)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_sample_record, glm::vec3, true)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_sample_record, glm::dvec3, false)->Arg(512)->Arg(131072);
BENCHMARK(BM_refine)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_sample, float, 2, 1)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_sample, float, 2, 4)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_sample, float, 4, 4)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_sample, float, 8, 4)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_sample, float, 16, 4)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_sample, float, 8, 8)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_sample, double, 8, 4)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_set, float, 2, 1)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_set, float, 8, 4)->Apply(cell_args);
BENCHMARK_TEMPLATE(BM_tree_set, float, 16, 4)->Apply(cell_args);
BENCHMARK(BM_linear_cdf_scan)->Apply(cell_args);

BENCHMARK_MAIN();
