// How records reach the cache. An estimator's finish() hands each record to a recorder:
//   rec.template record<Order>(const vertex_record<Spectrum>&)   — a record to learn from;
//   rec.reject()                                                 — a record refused (counted).
// immediate_recorder is the paper's exact online behaviour: every record updates the cache at
// once and may refine it. It is single-threaded: no query may run concurrently.
// staged_recorder buffers one thread's records during a stage, while the cache is immutable
// and any number of threads query it without locks (each estimate's snapshot is then exact);
// merge_stage() applies all buffers at the stage boundary in an order fixed by the keys the
// renderer gave, then refines, so the result does not depend on the number of threads.
#pragma once

#include "smc/radiance_cache.hpp"

#include <algorithm>
#include <cstdint>
#include <thread>
#include <vector>

namespace smc {

// Everything finish() knows about one record: where, which direction was traced, the radiance
// it brought back, and the query's snapshot (leaf, shape, cell, g̃) so the record can skip the
// lookups when the leaf has not changed since.
template <typename Spectrum>
struct vertex_record {
  glm::vec3 position;
  glm::vec3 direction;
  Spectrum radiance;  // L
  Spectrum control;   // g̃(ω) in use at query time (0 for cv0)
  std::uint32_t leaf;
  grid_shape shape;
  std::uint32_t cell;
};

template <typename Spectrum = glm::vec3>
class immediate_recorder {
 public:
  explicit immediate_recorder(radiance_cache<Spectrum>& cache) : cache_(&cache) {}

  template <cv_order Order>
  void record(const vertex_record<Spectrum>& r) {
    cache_->template record_hinted<Order>(r.leaf, r.shape, r.cell, r.position, r.direction,
                                          r.radiance, r.control);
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
// sample index), then the record's position within that path.
template <typename Spectrum>
struct staged_record {
  std::uint64_t key;
  std::uint32_t index;
  vertex_record<Spectrum> record;
};

template <typename Spectrum = glm::vec3>
class staged_recorder {
 public:
  // Starts a path: its records are keyed (key, 0), (key, 1), ... in the order they arrive,
  // which for a fixed cache and fixed random numbers is the same on every run.
  void begin_path(std::uint64_t key) {
    key_ = key;
    next_ = 0;
  }
  template <cv_order Order>
  void record(const vertex_record<Spectrum>& r) {
    buffer_.push_back({key_, next_++, r});
  }
  void reject() { ++rejected_; }

  const std::vector<staged_record<Spectrum>>& records() const { return buffer_; }
  std::uint64_t rejected() const { return rejected_; }
  std::size_t peak_records() const { return peak_; }
  // Empties the buffer, keeping its allocation for the next stage.
  void clear() {
    peak_ = std::max(peak_, buffer_.size());
    buffer_.clear();
    rejected_ = 0;
  }

 private:
  std::vector<staged_record<Spectrum>> buffer_;
  std::uint64_t key_ = 0, rejected_ = 0;
  std::uint32_t next_ = 0;
  std::size_t peak_ = 0;
};

// What one stage boundary did.
struct stage_summary {
  std::uint64_t records = 0, rejected = 0, leaves_touched = 0;
};

// The stage boundary: applies every buffered record to the cache, leaf by leaf in (key, index)
// order, on up to `threads` threads (each leaf's records are applied by one thread, so the
// result is identical for any thread count), then refines the touched leaves in increasing
// node order, then clears the buffers. Records use the g̃ their query evaluated (the cache did
// not change during the stage, so each record's leaf, shape and cell are still current).
template <typename Spectrum>
stage_summary merge_stage(radiance_cache<Spectrum>& cache,
                          std::vector<staged_recorder<Spectrum>>& buffers, unsigned threads = 1) {
  using entry = const staged_record<Spectrum>*;
  std::size_t total = 0;
  for (const auto& b : buffers) total += b.records().size();
  stage_summary summary;
  for (const auto& b : buffers) summary.rejected += b.rejected();
  // Counting sort by leaf, then by key within each leaf.
  std::uint32_t nodes = std::uint32_t(cache.tree().node_count());
  std::vector<std::uint32_t> start(std::size_t(nodes) + 1, 0);
  for (const auto& b : buffers)
    for (const auto& r : b.records()) ++start[std::size_t(r.record.leaf) + 1];
  for (std::uint32_t n = 0; n < nodes; ++n) start[n + 1] += start[n];
  std::vector<entry> sorted(total);
  {
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (const auto& b : buffers)
      for (const auto& r : b.records()) sorted[fill[r.record.leaf]++] = &r;
  }
  std::vector<std::uint32_t> touched;
  for (std::uint32_t n = 0; n < nodes; ++n)
    if (start[n + 1] > start[n]) touched.push_back(n);
  auto apply_range = [&](std::size_t first, std::size_t last, std::uint64_t* accepted,
                         std::uint64_t* rejected) {
    for (std::size_t t = first; t < last; ++t) {
      const std::uint32_t n = touched[t];
      std::sort(sorted.begin() + start[n], sorted.begin() + start[n + 1], [](entry a, entry b) {
        return a->key != b->key ? a->key < b->key : a->index < b->index;
      });
      for (std::uint32_t i = start[n]; i < start[n + 1]; ++i) {
        const auto& r = sorted[i]->record;
        if (cache.apply_to_leaf(n, r.cell, r.radiance, r.control))
          ++*accepted;
        else
          ++*rejected;
      }
    }
  };
  // Leaves split into contiguous groups of about equal record counts, one per thread.
  const unsigned workers = std::max(1u, std::min<unsigned>(threads, unsigned(touched.size())));
  std::vector<std::uint64_t> accepted(workers, 0), rejected(workers, 0);
  std::vector<std::size_t> bounds{0};
  for (std::size_t t = 0, w = 1; t < touched.size() && w < workers; ++t)
    if (std::uint64_t(start[touched[t] + 1]) * workers >= std::uint64_t(total) * w) {
      bounds.push_back(t + 1);
      ++w;
    }
  bounds.push_back(touched.size());
  if (bounds.size() <= 2) {
    apply_range(0, touched.size(), &accepted[0], &rejected[0]);
  } else {
    std::vector<std::thread> pool;
    for (std::size_t w = 0; w + 1 < bounds.size(); ++w)
      pool.emplace_back(apply_range, bounds[w], bounds[w + 1], &accepted[w], &rejected[w]);
    for (auto& th : pool) th.join();
  }
  for (unsigned w = 0; w < workers; ++w) {
    summary.records += accepted[w];
    summary.rejected += rejected[w];
  }
  cache.count_records(summary.records, summary.rejected);
  for (std::uint32_t n : touched) cache.refine_if_due(n);
  summary.leaves_touched = touched.size();
  for (auto& b : buffers) b.clear();
  return summary;
}

}  // namespace smc
