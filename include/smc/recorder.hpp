// How records reach the cache. An estimator's finish() hands each record to a recorder, and a
// renderer may hand it records of its own (cache_record.hpp: any traced direction):
//   rec.template record<Order>(const cache_record<Spectrum>&)    — a record to learn from;
//   rec.reject()                                                 — a record refused (counted).
// immediate_recorder is the paper's exact online behaviour: every record updates the cache at
// once and may refine it. It is single-threaded: no query may run concurrently.
// staged_recorder buffers one thread's records during a stage, while the cache is immutable
// and any number of threads query it without locks (each estimate's snapshot is then exact);
// merge_stage() applies all buffers at the stage boundary in an order fixed by the keys the
// renderer gave (begin_path: one unique key per path; a record of no begun path is rejected
// and counted), then refines and rebuilds the query snapshot, so the result does not depend
// on the number of threads.
//
// A staged record is 72 bytes for RGB float (key, index, leaf, cell, squared residual, the
// vertex policy's terms, L, g̃).
// It names its leaf by octree node: a record kept past a merge in which that leaf split is
// not applied to the wrong cells but counted as stale (stats().stale_records).
#pragma once

#include "smc/radiance_cache.hpp"

#include <algorithm>
#include <cassert>
#include <cstdint>
#include <limits>
#include <thread>
#include <vector>

namespace smc {

template <typename Spectrum = glm::vec3>
class immediate_recorder {
 public:
  explicit immediate_recorder(radiance_cache<Spectrum>& cache) : cache_(&cache) {}

  template <cv_order Order>
  void record(const cache_record<Spectrum>& r) {
    cache_->template record<Order>(r);
  }
  void reject() { cache_->count_rejected(); }

 private:
  radiance_cache<Spectrum>* cache_;
};

// A recorder that drops everything (e.g. to freeze a learned cache).
struct null_recorder {
  template <cv_order Order, typename R>
  void record(const R&) {}
  void reject() {}
};

// One buffered record and its merge key: the renderer's key for the path (e.g. pixel and
// sample index), then the record's position within that path. Only what the merge applies:
// the query's leaf and cell stand for position and direction.
template <typename Spectrum>
struct staged_record {
  std::uint64_t key;
  std::uint32_t index;
  std::uint32_t leaf;
  std::uint32_t cell;
  float residual2;
  policy_sample policy;  // !valid(): none
  Spectrum radiance;
  Spectrum cached_radiance;  // g̃(ω) of the query
};

// One per thread. Aligned to a cache line so that a vector of them (one per thread) does not
// share a line between threads: the counters are written on every record.
template <typename Spectrum = glm::vec3>
class alignas(64) staged_recorder {
 public:
  // A record without a hint (a direction no distribution drew) takes its hint from `cache`
  // (the stage's state, which the stage does not change); without a cache it is rejected and
  // counted (unhinted()).
  staged_recorder() = default;
  explicit staged_recorder(const radiance_cache<Spectrum>& cache) : cache_(&cache) {}
  explicit staged_recorder(const radiance_cache<Spectrum>&&) = delete;  // dangles
  // The cache hint-less records take their hints from (nullptr: none).
  const radiance_cache<Spectrum>* cache() const { return cache_; }

  // Starts a path: its records are keyed (key, 0), (key, 1), ... in the order they arrive,
  // which for a fixed cache and fixed random numbers is the same on every run. Call it once
  // per path, before its first record, with a key unique within the stage (e.g. the pixel
  // index and sample number): the merge order, and so the cache, is then independent of the
  // number of threads. A record before the first begin_path of a stage (clear() ends the
  // path) has no key that fixes its place: it is rejected and counted (unkeyed()).
  void begin_path(std::uint64_t key) {
    key_ = key;
    next_ = 0;
    begun_ = true;
  }
  template <cv_order Order>
  void record(const cache_record<Spectrum>& r) {
    if (!begun_) {
      ++rejected_;
      ++unkeyed_;
      return;
    }
    if (!is_finite(r.position)) return reject();  // no leaf, whatever its query's hint
    if (!r.hint && !cache_) {
      ++rejected_;
      ++unhinted_;
      return;
    }
    const std::optional<record_hint<Spectrum>> h =
        r.hint ? r.hint : cache_->template hint<Order>(r.position, r.direction);
    if (!h) return reject();  // a position or direction the cache would reject
    buffer_.push_back({key_, next_++, h->leaf, h->cell, r.residual2 ? *r.residual2 : no_residual,
                       r.policy ? *r.policy : no_policy, r.radiance, h->cached_radiance});
  }
  // Reserves room for n records (e.g. the previous stage's peak) so a stage allocates nothing.
  void reserve(std::size_t n) { buffer_.reserve(n); }
  void reject() { ++rejected_; }

  const std::vector<staged_record<Spectrum>>& records() const { return buffer_; }
  // Records rejected this stage (NaN/Inf radiance, records of no begun path, hint-less records
  // without a cache or of a position or direction the cache would reject), and the second and
  // third kind alone.
  std::uint64_t rejected() const { return rejected_; }
  std::uint64_t unkeyed() const { return unkeyed_; }
  std::uint64_t unhinted() const { return unhinted_; }
  std::size_t peak_records() const { return peak_; }
  // Empties the buffer, keeping its allocation for the next stage; ends the current path.
  void clear() {
    peak_ = std::max(peak_, buffer_.size());
    buffer_.clear();
    rejected_ = unkeyed_ = unhinted_ = 0;
    begun_ = false;
  }

 private:
  std::vector<staged_record<Spectrum>> buffer_;
  // a record without a residual (NaN: the leaf's residual moment ignores it)
  static constexpr float no_residual = std::numeric_limits<float>::quiet_NaN();
  // a record without policy terms (not valid(): the leaf's policy ignores it)
  static constexpr policy_sample no_policy{
      {{std::numeric_limits<float>::quiet_NaN(), 0.0f, 0.0f}, {0.0f, 0.0f, 0.0f}}};
  const radiance_cache<Spectrum>* cache_ = nullptr;
  std::uint64_t key_ = 0, rejected_ = 0, unkeyed_ = 0, unhinted_ = 0;
  std::uint32_t next_ = 0;
  bool begun_ = false;
  std::size_t peak_ = 0;
};

// Runs f(i) for i in [0, n) on up to `threads` std::threads (the default executor of
// merge_stage; a renderer passes its own pool instead).
struct thread_executor {
  unsigned threads = 1;
  template <typename F>
  void operator()(std::size_t n, F&& f) const {
    if (threads <= 1 || n <= 1) {
      for (std::size_t i = 0; i < n; ++i) f(i);
      return;
    }
    std::vector<std::thread> pool;
    for (std::size_t i = 0; i < n; ++i) pool.emplace_back([&f, i] { f(i); });
    for (auto& th : pool) th.join();
  }
};

// The stage boundary: applies every buffered record to the cache, leaf by leaf in (key, index)
// order, the leaves split into `tasks` contiguous groups of about equal record counts run by
// `parallel(tasks, f)` (each leaf's records are applied by one task, so the result is
// identical for any executor and any number of tasks); then refines the touched leaves in
// increasing node order, rebuilds the query snapshot and clears the buffers. Records use the
// g̃ their query evaluated (the cache did not change during the stage); a record whose leaf
// has split since (kept across an earlier merge) is counted as stale and dropped.
template <typename Spectrum, typename Executor>
stage_summary merge_stage(radiance_cache<Spectrum>& cache,
                          std::vector<staged_recorder<Spectrum>>& buffers, unsigned tasks,
                          Executor&& parallel) {
  using entry = const staged_record<Spectrum>*;
  using apply = typename radiance_cache<Spectrum>::apply_result;
  std::size_t total = 0;
  for (const auto& b : buffers) total += b.records().size();
  stage_summary summary;
  for (const auto& b : buffers) {
    summary.rejected += b.rejected();
    summary.unkeyed += b.unkeyed();
    summary.unhinted += b.unhinted();
    assert(b.cache() == nullptr || b.cache() == &cache);  // a recorder of this cache
  }
  // Counting sort by leaf (node ids beyond the tree are stale: one bucket at the end), then
  // by key within each leaf.
  const std::uint32_t nodes = std::uint32_t(cache.tree().node_count());
  auto bucket = [nodes](std::uint32_t leaf) { return leaf < nodes ? leaf : nodes; };
  std::vector<std::uint32_t> start(std::size_t(nodes) + 2, 0);
  for (const auto& b : buffers)
    for (const auto& r : b.records()) ++start[std::size_t(bucket(r.leaf)) + 1];
  for (std::uint32_t n = 0; n <= nodes; ++n) start[n + 1] += start[n];
  std::vector<entry> sorted(total);
  {
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (const auto& b : buffers)
      for (const auto& r : b.records()) sorted[fill[bucket(r.leaf)]++] = &r;
  }
  summary.stale += start[nodes + 1] - start[nodes];
  std::vector<std::uint32_t> touched;
  for (std::uint32_t n = 0; n < nodes; ++n)
    if (start[n + 1] > start[n]) touched.push_back(n);
  struct counts {
    std::uint64_t accepted = 0, rejected = 0, stale = 0;
  };
  auto apply_range = [&](std::size_t first, std::size_t last, counts& out) {
    if (first >= last) return;
    counts c;  // on this thread's stack: the workers' slots share cache lines
    auto order = [](entry a, entry b) {
      return a->key != b->key ? a->key < b->key : a->index < b->index;
    };
    // A recorder whose paths were traced in key order holds its records in that order, so a
    // leaf's records are one sorted run per recorder: one or two runs need only a linear merge.
    std::vector<entry> scratch;
    for (std::size_t t = first; t < last; ++t) {
      const auto lo = sorted.begin() + start[touched[t]],
                 hi = sorted.begin() + start[touched[t] + 1];
      const auto mid = std::is_sorted_until(lo, hi, order);
      if (mid == hi) continue;
      if (std::is_sorted(mid, hi, order)) {
        scratch.resize(std::size_t(hi - lo));
        std::merge(lo, mid, mid, hi, scratch.begin(), order);
        std::copy(scratch.begin(), scratch.end(), lo);
      } else {
        std::sort(lo, hi, order);
      }
    }
    // the leaves' records are contiguous in leaf order: one pass, prefetching ahead. Keys must
    // be unique per path (begin_path): equal (key, index) pairs would make the order, and so
    // the cache, depend on how paths were spread over threads.
    const std::uint32_t begin = start[touched[first]], end = start[touched[last - 1] + 1];
    for (std::uint32_t i = begin; i + 1 < end; ++i)
      assert(sorted[i]->leaf != sorted[i + 1]->leaf || sorted[i]->key != sorted[i + 1]->key ||
             sorted[i]->index != sorted[i + 1]->index);
    constexpr std::uint32_t ahead = 6;
    for (std::uint32_t i = begin; i < end; ++i) {
      if (i + ahead < end) cache.prefetch_record(sorted[i + ahead]->leaf, sorted[i + ahead]->cell);
      const auto& r = *sorted[i];
      const apply res =
          cache.apply_to_leaf(r.leaf, r.cell, r.radiance, r.cached_radiance, r.residual2, r.policy);
      c.accepted += res == apply::applied;
      c.rejected += res == apply::rejected;
      c.stale += res == apply::stale;
    }
    for (std::size_t t = first; t < last; ++t) cache.flush_leaf(touched[t]);
    out = c;
  };
  // Leaves split into contiguous groups of about equal record counts, one per task.
  const std::size_t workers =
      std::max<std::size_t>(1, std::min<std::size_t>(tasks, touched.size()));
  std::vector<counts> part(workers);
  std::vector<std::size_t> bounds{0};
  for (std::size_t t = 0, w = 1; t < touched.size() && w < workers; ++t)
    if (std::uint64_t(start[touched[t] + 1]) * workers >= std::uint64_t(total) * w) {
      bounds.push_back(t + 1);
      ++w;
    }
  bounds.push_back(touched.size());
  parallel(bounds.size() - 1,
           [&](std::size_t w) { apply_range(bounds[w], bounds[w + 1], part[w]); });
  for (const auto& c : part) {
    summary.records += c.accepted;
    summary.rejected += c.rejected;
    summary.stale += c.stale;
  }
  cache.count_records(summary.records, summary.rejected, summary.stale);
  for (std::uint32_t n : touched) cache.refine_if_due(n);
  cache.finish_stage();
  summary.leaves_touched = touched.size();
  for (auto& b : buffers) b.clear();
  return summary;
}

// merge_stage on up to `threads` std::threads.
template <typename Spectrum>
stage_summary merge_stage(radiance_cache<Spectrum>& cache,
                          std::vector<staged_recorder<Spectrum>>& buffers, unsigned threads = 1) {
  return merge_stage(cache, buffers, threads, thread_executor{threads});
}

}  // namespace smc
