// Cost of one in-scatter vertex, begin + finish, in a cache whose leaves at the queried region
// are at octree depth 4, 5 or 6 (512, 2048, 8192 cells), for is0_cv0 (no cache), is1_cv2 and
// is1_cv2 with the defensive mixture: with immediate learning (the record applied at once,
// the snapshot refreshed), and staged (the record buffered, the merge of every 4096 records
// included in the time); the phase-aware forms at g = 0.6. Also the ray-marching step, one ray-cv
// segment (begin, one continuation, finish; staged) and the point lookup alone.
//
//   build/release/bench/smc-bench-estimator --benchmark_out=est.json --benchmark_out_format=json
#include "smc/estimator.hpp"
#include "smc/random.hpp"
#include "smc/ray_estimator.hpp"

#include "trained_cache.hpp"

#include <benchmark/benchmark.h>

#include <glm/geometric.hpp>

#include <cmath>
#include <vector>

namespace {

using namespace smc;
using smc_bench::field;
using smc_bench::region_point;
using smc_bench::trained_cache;

template <typename Strategy>
void BM_inscatter_vertex(benchmark::State& state) {
  const auto depth = std::uint32_t(state.range(0));
  auto cache = trained_cache(depth);
  const inscatter_estimator<Strategy> est(cache, float(state.range(1)) / 100.0f);
  immediate_recorder<> rec(cache);
  const henyey_greenstein phase(0.3f);
  pcg32 rng(2, 2);
  const float size = 2.0f / float(1u << depth) * 2.0f;
  std::vector<glm::vec3> points(4096);
  std::vector<glm::vec3> us(4096);
  for (auto& p : points) p = region_point(rng, size);
  for (auto& u : us) u = {rng.next_float(), rng.next_float(), rng.next_float()};
  std::size_t i = 0;
  for (auto _ : state) {
    const std::size_t j = i++ & 4095;
    const auto s = est.begin(points[j], {0, 0, 1}, phase, us[j]);
    const glm::vec3 L = field(s.direction());
    benchmark::DoNotOptimize(est.finish(s, L, rec));
  }
  const auto st = cache.stats();
  state.counters["leaf_cells"] = double(cache.leaf(cache.leaf_at(points[0])).cells());
  state.counters["depth"] = double(st.depth);
  state.counters["leaves"] = double(st.leaves);
}

// begin + finish into a staged recorder, the merge every 4096 vertices inside the timing.
template <typename Strategy>
void BM_inscatter_vertex_staged(benchmark::State& state) {
  const auto depth = std::uint32_t(state.range(0));
  auto cache = trained_cache(depth, state.range(2) != 0);
  const inscatter_estimator<Strategy> est(cache, float(state.range(1)) / 100.0f);
  std::vector<staged_recorder<glm::vec3>> rec(1);
  rec[0].reserve(4096);
  const henyey_greenstein phase(0.3f);
  pcg32 rng(2, 2);
  const float size = 2.0f / float(1u << depth) * 2.0f;
  std::vector<glm::vec3> points(4096), us(4096);
  for (auto& p : points) p = region_point(rng, size);
  for (auto& u : us) u = {rng.next_float(), rng.next_float(), rng.next_float()};
  std::size_t i = 0;
  rec[0].begin_path(0);
  for (auto _ : state) {
    const std::size_t j = i++ & 4095;
    const auto s = est.begin(points[j], {0, 0, 1}, phase, us[j]);
    benchmark::DoNotOptimize(est.finish(s, field(s.direction()), rec[0]));
    if (j == 4095) {
      merge_stage(cache, rec);
      rec[0].begin_path(i);
    }
  }
  state.counters["record_bytes"] = double(sizeof(staged_record<glm::vec3>));
}

// begin + finish of is1_cv2 at HG g = 0.6, staged (merges and the snapshot rebuilds with the
// leaves' projections inside the timing), by how the vertex follows Φ: 0 the paper's control
// variate and sampling (no phase awareness), 1 the product form (O(cells)), 2 the harmonic
// form (O(1)); docs/results.md, "Anisotropy: the harmonic control variate".
template <int Method>
void BM_phase_aware_vertex_staged(benchmark::State& state) {
  const auto depth = std::uint32_t(state.range(0));
  auto cache = trained_cache(depth);
  cache.set_harmonics(Method == 2);
  const inscatter_estimator<is1_cv2> est(
      cache, default_defensive, Method != 0,
      Method == 2 ? phase_method::harmonic : phase_method::product);
  std::vector<staged_recorder<glm::vec3>> rec(1);
  rec[0].reserve(4096);
  const henyey_greenstein phase(0.6f);
  pcg32 rng(2, 2);
  const float size = 2.0f / float(1u << depth) * 2.0f;
  std::vector<glm::vec3> points(4096), us(4096), wos(4096);
  for (auto& p : points) p = region_point(rng, size);
  for (auto& u : us) u = {rng.next_float(), rng.next_float(), rng.next_float()};
  for (auto& w : wos) w = sample_uniform_sphere({rng.next_float(), rng.next_float()});
  std::size_t i = 0;
  rec[0].begin_path(0);
  for (auto _ : state) {
    const std::size_t j = i++ & 4095;
    const auto s = est.begin(points[j], wos[j], phase, us[j]);
    benchmark::DoNotOptimize(est.finish(s, field(s.direction()), rec[0]));
    if (j == 4095) {
      merge_stage(cache, rec);
      rec[0].begin_path(i);
    }
  }
  state.counters["leaf_cells"] = double(cache.leaf(cache.leaf_at(points[0])).cells());
}

// One ray-cv segment through the trained region: begin (4 knots, s = 1: one continuation),
// scatter, finish into a staged recorder, the merges inside the timing.
void BM_ray_segment_staged(benchmark::State& state) {
  const auto depth = std::uint32_t(state.range(0));
  auto cache = trained_cache(depth);
  const ray_estimator<is1_cv2> est(cache);
  std::vector<staged_recorder<glm::vec3>> rec(1);
  rec[0].reserve(4096);
  const isotropic_phase phase;
  pcg32 rng(5, 5);
  const float size = 2.0f / float(1u << depth) * 2.0f;
  std::vector<glm::vec3> origins(4096), dirs(4096), us(4096);
  std::vector<glm::vec2> u2(4096);
  for (std::size_t k = 0; k < 4096; ++k) {
    origins[k] = region_point(rng, size);
    dirs[k] = st_to_direction({rng.next_float(), rng.next_float()});
    us[k] = {rng.next_float(), rng.next_float(), rng.next_float()};
    u2[k] = {rng.next_float(), rng.next_float()};
  }
  std::size_t i = 0;
  rec[0].begin_path(0);
  for (auto _ : state) {
    const std::size_t j = i++ & 4095;
    const auto seg =
        est.begin(origins[j], dirs[j], 0.0f, size, 3.0f, 0.8f, fixed_splitting{1.0f}, u2[j]);
    glm::vec3 v = seg.base(glm::vec3(0.5f));
    const auto c = est.scatter(seg, 0, phase, us[j]);
    v += est.finish(c, field(c.direction()), rec[0]);
    benchmark::DoNotOptimize(v);
    if (j == 4095) {
      merge_stage(cache, rec);
      rec[0].begin_path(i);
    }
  }
}

void BM_step_vertex(benchmark::State& state) {
  const auto depth = std::uint32_t(state.range(0));
  auto cache = trained_cache(depth);
  const step_estimator<is1_cv2> est(cache, 0.1f);
  immediate_recorder<> rec(cache);
  const isotropic_phase phase;
  pcg32 rng(3, 3);
  const float size = 2.0f / float(1u << depth) * 2.0f;
  const glm::vec3 dir = glm::normalize(glm::vec3(0.3f, 0.4f, 0.8f));
  std::size_t i = 0;
  std::vector<glm::vec3> points(4096);
  std::vector<glm::vec4> us(4096);
  for (auto& p : points) p = region_point(rng, size);
  for (auto& u : us) u = {rng.next_float(), rng.next_float(), rng.next_float(), rng.next_float()};
  for (auto _ : state) {
    const std::size_t j = i++ & 4095;
    const auto s = est.begin(points[j], dir, 0.7f, 0.25f, phase, us[j]);
    benchmark::DoNotOptimize(est.finish(s, field(s.direction()), rec));
  }
}

// A point lookup alone: the snapshot's (view, counted) or the octree's descent (leaf_at).
template <bool Snapshot>
void BM_lookup(benchmark::State& state) {
  const auto depth = std::uint32_t(state.range(0));
  const auto cache = trained_cache(depth);
  pcg32 rng(4, 4);
  const float size = 2.0f / float(1u << depth) * 2.0f;
  std::vector<glm::vec3> points(4096);
  for (auto& p : points) p = region_point(rng, size);
  std::size_t i = 0;
  for (auto _ : state) {
    if constexpr (Snapshot)
      benchmark::DoNotOptimize(cache.view(points[i++ & 4095]).mean());
    else
      benchmark::DoNotOptimize(cache.leaf_at(points[i++ & 4095]));
  }
}

}  // namespace

BENCHMARK_TEMPLATE(BM_inscatter_vertex, is0_cv0)->Args({4, 0})->Args({6, 0});
BENCHMARK_TEMPLATE(BM_inscatter_vertex, is1_cv2)->Args({4, 0})->Args({5, 0})->Args({6, 0});
BENCHMARK_TEMPLATE(BM_inscatter_vertex, is1_cv2)->Args({4, 10})->Args({6, 10});
BENCHMARK_TEMPLATE(BM_inscatter_vertex, is0_cv2)->Args({4, 0});
// the third argument: the vertex policy on (docs/results.md, "Safe by default")
BENCHMARK_TEMPLATE(BM_inscatter_vertex_staged, is1_cv2)
    ->Args({4, 10, 0})
    ->Args({6, 10, 0})
    ->Args({4, 10, 1})
    ->Args({6, 10, 1});
BENCHMARK_TEMPLATE(BM_inscatter_vertex_staged, is0_cv0)->Args({4, 0, 0});
BENCHMARK_TEMPLATE(BM_phase_aware_vertex_staged, 0)->Arg(4)->Arg(5);
BENCHMARK_TEMPLATE(BM_phase_aware_vertex_staged, 1)->Arg(4)->Arg(5);
BENCHMARK_TEMPLATE(BM_phase_aware_vertex_staged, 2)->Arg(4)->Arg(5);
BENCHMARK(BM_ray_segment_staged)->Arg(4)->Arg(6);
BENCHMARK(BM_step_vertex)->Arg(4)->Arg(6);
BENCHMARK_TEMPLATE(BM_lookup, true)->Arg(4)->Arg(6);
BENCHMARK_TEMPLATE(BM_lookup, false)->Arg(4)->Arg(6);

BENCHMARK_MAIN();
