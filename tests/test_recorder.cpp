// Staged learning: lock-free concurrent queries during a stage, and a merge whose result does
// not depend on how records were spread over threads or on the merge's own thread count.
#include "smc/estimator.hpp"
#include "smc/random.hpp"

#include "cache_compare.hpp"
#include "fields.hpp"

#include <catch2/catch.hpp>

#include <functional>
#include <limits>
#include <thread>
#include <vector>

using namespace smc;

namespace {
radiance_cache_config config() {
  radiance_cache_config c;
  c.threshold = 16.0;
  c.max_depth = 5;
  return c;
}

// `stages` stages of `per_stage` paths, path k recorded by thread k % threads; the merge uses
// merge_threads threads. Returns the final cache.
radiance_cache<glm::vec3> learn(unsigned threads, unsigned merge_threads, int stages, int per_stage,
                                bool policy = false, bool descending = false) {
  radiance_cache_config cfg = config();
  cfg.policy.enabled = policy;
  radiance_cache<glm::vec3> cache(cfg);
  const inscatter_estimator<is1_cv2> est(cache);
  const isotropic_phase iso;
  std::vector<staged_recorder<glm::vec3>> buffers(threads);
  for (int stage = 0; stage < stages; ++stage) {
    std::vector<std::thread> pool;
    for (unsigned t = 0; t < threads; ++t)
      pool.emplace_back([&, t] {
        for (int i = int(t); i < per_stage; i += int(threads)) {
          // descending: each recorder's records out of key order (the merge must sort them)
          const int k = descending ? per_stage - 1 - i : i;
          const std::uint64_t key =
              std::uint64_t(stage) * std::uint64_t(per_stage) + std::uint64_t(k);
          pcg32 rng(key, 3);  // per path: the same numbers whichever thread runs it
          buffers[t].begin_path(key);
          const glm::vec3 x =
              glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
          for (int depth = 0; depth < 2; ++depth) {  // two records per path
            const auto s = est.begin(x, {0, 0, 1}, iso,
                                     {rng.next_float(), rng.next_float(), rng.next_float()});
            est.finish(s, smc_test::field(smc_test::field_kind::lobe, s.direction()), buffers[t]);
          }
        }
      });
    for (auto& th : pool) th.join();
    merge_stage(cache, buffers, merge_threads);
  }
  return cache;
}

}  // namespace

TEST_CASE("staged merge: identical caches for 1, 2 and 3 threads (threads)", "[recorder]") {
  const auto one = learn(1, 1, 6, 4000);
  const auto two = learn(2, 2, 6, 4000);
  const auto two_serial_merge = learn(2, 1, 6, 4000);
  CHECK(one.stats().splits > 0);
  CHECK(one.stats().records == 6u * 4000u * 2u);
  CHECK(smc_test::same_cache(one, two));
  CHECK(smc_test::same_cache(one, two_serial_merge));
  // a leaf's records: one sorted run per recorder (merged), three runs or records out of
  // order (sorted)
  CHECK(smc_test::same_cache(one, learn(3, 2, 6, 4000)));
  CHECK(smc_test::same_cache(one, learn(2, 2, 6, 4000, false, true)));
  // with the vertex policy (plain leaves record only their exploring vertices)
  const auto one_p = learn(1, 1, 6, 4000, true), two_p = learn(2, 2, 6, 4000, true);
  CHECK(one_p.stats().records > 0);
  CHECK(smc_test::same_cache(one_p, two_p));
}

TEST_CASE("a stage's queries see one immutable cache (threads)", "[recorder]") {
  // Queries from two threads during a stage return exactly what one thread gets.
  radiance_cache<glm::vec3> cache = learn(1, 1, 3, 4000);
  const inscatter_estimator<is1_cv2> est(cache);
  const isotropic_phase iso;
  std::vector<float> a(20000), b(20000);
  auto query = [&](std::vector<float>& out) {
    for (std::size_t i = 0; i < out.size(); ++i) {
      pcg32 rng(i, 9);
      const glm::vec3 x =
          glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
      out[i] =
          est.begin(x, {0, 0, 1}, iso, {rng.next_float(), rng.next_float(), rng.next_float()}).pdf;
    }
  };
  std::thread t1(query, std::ref(a)), t2(query, std::ref(b));
  t1.join();
  t2.join();
  CHECK(a == b);
}

TEST_CASE("staged recorder buffers, counts rejections and clears", "[recorder]") {
  radiance_cache<glm::vec3> cache(config());
  const inscatter_estimator<is1_cv2> est(cache);
  std::vector<staged_recorder<glm::vec3>> buffers(1);
  const isotropic_phase iso;
  buffers[0].begin_path(7);
  const auto s = est.begin({0, 0, 0}, {0, 0, 1}, iso, {0.5f, 0.5f, 0.5f});
  est.finish(s, glm::vec3(1.0f), buffers[0]);
  est.finish(s, glm::vec3(std::numeric_limits<float>::quiet_NaN()), buffers[0]);
  REQUIRE(buffers[0].records().size() == 1);
  CHECK(buffers[0].records()[0].key == 7);
  CHECK(buffers[0].records()[0].index == 0);
  CHECK(cache.stats().records == 0);  // nothing reaches the cache before the stage ends
  const auto summary = merge_stage(cache, buffers);
  CHECK(summary.records == 1);
  CHECK(summary.rejected == 1);
  CHECK(cache.stats().records == 1);
  CHECK(cache.stats().rejected_records == 1);
  CHECK(buffers[0].records().empty());
  CHECK(buffers[0].peak_records() == 1);
}

TEST_CASE("a record before begin_path is rejected and counted, not given a key", "[recorder]") {
  radiance_cache<glm::vec3> cache(config());
  const inscatter_estimator<is1_cv2> est(cache);
  std::vector<staged_recorder<glm::vec3>> buffers(1);
  const isotropic_phase iso;
  const auto s = est.begin({0, 0, 0}, {0, 0, 1}, iso, {0.5f, 0.5f, 0.5f});
  est.finish(s, glm::vec3(1.0f), buffers[0]);  // no path begun
  CHECK(buffers[0].records().empty());
  CHECK(buffers[0].unkeyed() == 1);
  buffers[0].begin_path(3);
  est.finish(s, glm::vec3(1.0f), buffers[0]);
  REQUIRE(buffers[0].records().size() == 1);
  const auto summary = merge_stage(cache, buffers);
  CHECK(summary.records == 1);
  CHECK(summary.rejected == 1);
  CHECK(summary.unkeyed == 1);
  CHECK(cache.stats().rejected_records == 1);
  // the merge ended the path: a record of the next stage needs its own begin_path
  est.finish(s, glm::vec3(1.0f), buffers[0]);
  CHECK(buffers[0].records().empty());
  CHECK(buffers[0].unkeyed() == 1);
}

TEST_CASE("a record kept across a merge in which its leaf split is stale, counted, dropped",
          "[recorder]") {
  radiance_cache<glm::vec3> cache(config());
  const inscatter_estimator<is1_cv2> est(cache);
  const isotropic_phase iso;
  pcg32 rng(11, 3);
  std::vector<staged_recorder<glm::vec3>> kept(1), current(1);
  kept[0].begin_path(0);
  for (int i = 0; i < 10; ++i) {  // records for the unrefined root, held back
    const auto s = est.begin({0.5f, 0.5f, 0.5f}, {0, 0, 1}, iso,
                             {rng.next_float(), rng.next_float(), rng.next_float()});
    est.finish(s, glm::vec3(100.0f), kept[0]);
  }
  REQUIRE(kept[0].records()[0].leaf == 0);
  // a stage that makes the root split
  for (int i = 0; i < 200; ++i) {
    current[0].begin_path(std::uint64_t(i) + 1);
    const glm::vec3 x =
        glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
    const auto s =
        est.begin(x, {0, 0, 1}, iso, {rng.next_float(), rng.next_float(), rng.next_float()});
    est.finish(s, smc_test::field(smc_test::field_kind::smooth, s.direction()), current[0]);
  }
  merge_stage(cache, current);
  REQUIRE(cache.stats().splits > 0);
  REQUIRE_FALSE(cache.is_leaf(0));
  const auto before = cache.stats();
  const glm::vec3 g_before = cache.leaf(cache.leaf_at({0.5f, 0.5f, 0.5f})).mean();
  const auto summary = merge_stage(cache, kept);
  CHECK(summary.stale == 10);
  CHECK(summary.records == 0);
  CHECK(cache.stats().stale_records == before.stale_records + 10);
  CHECK(cache.stats().records == before.records);
  CHECK(cache.leaf(cache.leaf_at({0.5f, 0.5f, 0.5f})).mean() == g_before);  // nothing landed
  // a record whose leaf did not split is still applied after a later merge
  std::vector<staged_recorder<glm::vec3>> late(1);
  late[0].begin_path(1000);
  const auto s = est.begin({0.5f, 0.5f, 0.5f}, {0, 0, 1}, iso, {0.2f, 0.4f, 0.6f});
  est.finish(s, glm::vec3(1.0f), late[0]);
  std::vector<staged_recorder<glm::vec3>> empty(1);
  merge_stage(cache, empty);  // a merge in between that splits nothing
  CHECK(merge_stage(cache, late).records == 1);
}

TEST_CASE("a staged record is 88 bytes for RGB float", "[recorder]") {
  CHECK(sizeof(staged_record<glm::vec3>) == 88);
}
