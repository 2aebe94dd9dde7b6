// The 5D radiance cache: a spatial octree whose leaves hold directional caches, refining
// itself as records arrive (§4.3-§4.4; method.md, "Refinement and the root").
//
// It starts as one node over the medium's bounds with a 2 × 1 cache. A leaf refines when its
// mean record counter reaches the threshold T (the method's one parameter):
//   1. its directional resolution doubles (each cell copied into four sub-cells);
//   2. the node splits into 8 children, each getting a copy of that cache;
//   3. every counter of the copies is divided by 32 (= 2^5, the split's dimensionality),
//      rounding down but never below 1 (inheritance).
// Beyond max_directional_depth (a configuration, off by default) step 1 is skipped and the
// counters are divided by 8 (= 2^3): the split is spatial only.
// The root may not refine until both of its cells have q > 0; by induction every PDF below
// it is then strictly positive everywhere. Until its first refinement the root samples
// uniformly (§4.3): its PDF would rest on a handful of records. A refinement is refused, and
// counted, when the leaf is at max_depth or when the split would take the allocations past
// memory_budget.
//
// Queries go through snapshot() (snapshot.hpp: flat arrays, one leaf header per leaf), which
// the cache keeps current: an immediate record refreshes its leaf's header, a refinement or
// the end of a stage (finish_stage) rebuilds it.
//
// Thread safety: const queries (view, leaf_at, leaf, ...) may run concurrently with each
// other; record(), apply_to_leaf() and refinement must not run concurrently with anything
// (immediate learning is single-threaded; see recorder.hpp).
#pragma once

#include "smc/cache_record.hpp"
#include "smc/directional_cache.hpp"
#include "smc/octree.hpp"
#include "smc/radiance_cache_config.hpp"
#include "smc/snapshot.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace smc {

template <typename Spectrum>
class radiance_cache;
template <typename Spectrum>
class staged_recorder;

// What one stage boundary did (merge_stage, recorder.hpp).
struct stage_summary {
  std::uint64_t records = 0, rejected = 0, stale = 0, leaves_touched = 0;
  std::uint64_t unkeyed = 0;   // of the rejected: records made before their path's begin_path
  std::uint64_t unhinted = 0;  // of the rejected: hint-less records to a recorder without a cache
};
template <typename Spectrum, typename Executor>
stage_summary merge_stage(radiance_cache<Spectrum>&, std::vector<staged_recorder<Spectrum>>&,
                          unsigned, Executor&&);

template <typename Spectrum = glm::vec3>
class radiance_cache {
 public:
  using spectrum = Spectrum;
  using leaf_cache = directional_cache<Spectrum>;
  using tree_type = octree<leaf_cache>;
  using index = typename tree_type::index;

  explicit radiance_cache(const radiance_cache_config& config)
      : config_((config.validate(), config)), tree_(config.bounds, root_cache()) {
    leaf_heap_bytes_ = tree_.payload(tree_type::root).heap_bytes();
    snapshot_.rebuild(tree_, config_.harmonics);
    if (bytes() > config_.memory_budget)
      throw std::invalid_argument(
          "smc::radiance_cache_config: memory_budget is below the empty cache's size");
  }
  // Copies rebuild the snapshot (it points into the leaves); moves take it as it is, since
  // moving the arrays keeps every element where it is: O(1), no allocation.
  radiance_cache(const radiance_cache& o)
      : config_(o.config_),
        tree_(o.tree_),
        records_(o.records_),
        splits_(o.splits_),
        refused_depth_(o.refused_depth_),
        refused_budget_(o.refused_budget_),
        rejected_(o.rejected_),
        stale_(o.stale_),
        stages_(o.stages_),
        leaf_heap_bytes_(o.leaf_heap_bytes_) {
    snapshot_.rebuild(tree_, config_.harmonics);
  }
  radiance_cache(radiance_cache&&) noexcept = default;
  radiance_cache& operator=(const radiance_cache& o) {
    if (this != &o) {
      radiance_cache copy(o);
      *this = std::move(copy);
    }
    return *this;
  }
  radiance_cache& operator=(radiance_cache&&) noexcept = default;
  ~radiance_cache() = default;

  // The counters that are part of a cache's state (serialize.hpp).
  struct counters {
    std::uint64_t records = 0, splits = 0, refused_depth = 0, refused_budget = 0, rejected = 0;
  };
  // A cache from stored parts (serialize.hpp): validates the configuration, that every leaf's
  // resolution matches its depth (2^(d+1) × 2^d), that only an unrefined root samples
  // uniformly, and that counters below the root are ≥ 1. Throws std::invalid_argument.
  radiance_cache(const radiance_cache_config& config, tree_type tree, const counters& c)
      : config_((config.validate(), config)), tree_(std::move(tree)) {
    const auto& nodes = tree_.nodes();
    for (index n = 0; n < index(nodes.size()); ++n) {
      if (nodes[n].first_child != 0) continue;
      const leaf_cache& leaf = tree_.payload(n);
      const std::uint32_t d = nodes[n].depth;
      if (d > 12 || !(leaf.shape() == config_.shape_at(d)))
        throw std::invalid_argument(
            "smc::radiance_cache: a leaf's resolution does not match its depth");
      if (leaf.forced_uniform_pdf() != (n == tree_type::root))
        throw std::invalid_argument(
            "smc::radiance_cache: only the unrefined root samples uniformly");
      if (d > 0)
        for (std::uint32_t k = 0; k < leaf.cells(); ++k)
          if (leaf.counter(k) < 1)
            throw std::invalid_argument("smc::radiance_cache: a refined leaf has a zero counter");
    }
    if (tree_.bounds().lower != config_.bounds.lower ||
        tree_.bounds().upper != config_.bounds.upper)
      throw std::invalid_argument(
          "smc::radiance_cache: the octree's bounds differ from the configuration's");
    // the array capacities the splits would have grown (so bytes() matches the saved cache's)
    std::size_t node_cap = 1, leaf_cap = 1;
    for (std::size_t k = 1; 8 * k + 1 <= nodes.size(); ++k) {
      node_cap = grown(node_cap, 8 * k + 1);
      leaf_cap = grown(leaf_cap, 7 * k + 1);
    }
    tree_.reserve(node_cap, leaf_cap);
    leaf_heap_bytes_ = 0;
    tree_.for_each_leaf(
        [&](index, const leaf_cache& leaf) { leaf_heap_bytes_ += leaf.heap_bytes(); });
    records_ = c.records;
    splits_ = c.splits;
    refused_depth_ = c.refused_depth;
    refused_budget_ = c.refused_budget;
    rejected_ = c.rejected;
    snapshot_.rebuild(tree_, config_.harmonics);
  }
  counters state_counters() const {
    return {records_, splits_, refused_depth_, refused_budget_, rejected_};
  }

  const radiance_cache_config& config() const { return config_; }
  // Turns the leaves' spherical-harmonic projections on or off (config().harmonics), e.g. on
  // a loaded cache; rebuilds the snapshot (a stage boundary for the readers).
  // Throws std::length_error (and stays off) if the harmonics' arrays would take the cache
  // past its memory budget.
  void set_harmonics(bool on) {
    config_.harmonics = on;
    snapshot_.rebuild(tree_, config_.harmonics);
    if (on && bytes() > config_.memory_budget) {
      set_harmonics(false);
      throw std::length_error(
          "smc::radiance_cache::set_harmonics: the harmonics would exceed memory_budget");
    }
  }
  // Replaces the vertex policy's settings (e.g. on a loaded cache): every leaf's choice is
  // brought within them and the snapshot rebuilt (a stage boundary for the readers);
  // std::invalid_argument for invalid settings.
  void set_policy(const vertex_policy_config& p) {
    p.validate();
    config_.policy = p;
    for (index n = 0; n < index(tree_.node_count()); ++n) {
      if (!tree_.is_leaf(n)) continue;
      leaf_cache& c = tree_.payload(n);
      c.set_policy(c.policy(),
                   p.enabled ? policy_moments::allowed(c.choice(), p) : vertex_choice{});
    }
    snapshot_.rebuild(tree_, config_.harmonics);
  }
  const tree_type& tree() const { return tree_; }

  // The leaf containing x (clamped into the bounds if outside; counted).
  index leaf_at(const glm::vec3& x) const { return tree_.locate(x).leaf; }
  const leaf_cache& leaf(index n) const { return tree_.payload(n); }

  // The query snapshot, and one vertex's leaf located once (a point outside the bounds is
  // clamped into them and counted, as by leaf_at).
  const cache_snapshot<Spectrum>& snapshot() const { return snapshot_; }
  leaf_view<Spectrum> view(const glm::vec3& x) const {
    count_if_outside(x);
    return snapshot_.view_at(x);
  }
  // Counts x among stats().outside_points if it is outside the bounds (for lookups made
  // through snapshot() directly); true if it was.
  bool count_if_outside(const glm::vec3& x) const { return tree_.count_if_outside(x); }

  // Visits the leaves the segment o + t·d, t ∈ [t0, t1], crosses: f(t_in, t_out, leaf), in
  // order (the ray control variate sums leaf means against transmittance with it, §8).
  template <typename F>
  void for_each_leaf_along(const glm::vec3& o, const glm::vec3& d, float t0, float t1,
                           F&& f) const {
    tree_.for_each_leaf_along(o, d, t0, t1, std::forward<F>(f));
  }
  bool is_leaf(index n) const { return tree_.is_leaf(n); }

  // Adds the record (x, ω, L) to the leaf at x (docs/method.md, "Directional cache"), then
  // refines that leaf if its criterion is met. With a hint whose leaf still has its shape, the
  // record goes to the hinted cell with the hinted g̃, without a lookup (a hint of another
  // shape, or of a cell the leaf does not have, is ignored: x is looked up); with a residual,
  // that goes to the leaf's residual moment. Returns false if rejected (counted: non-finite L
  // or g̃, a non-finite position; without a usable hint, a bad direction).
  template <cv_order Order>
  bool record(const cache_record<Spectrum>& r) {
    // a NaN position has no leaf, whatever hint its query clamped it to (docs/robustness.md)
    if (!finite_position(r.position)) return reject();
    index n = r.hint ? r.hint->leaf : index(0);
    std::uint32_t cell = 0;
    Spectrum before{};
    if (r.hint && n < tree_.node_count() && tree_.is_leaf(n) &&
        tree_.payload(n).shape() == r.hint->shape && r.hint->cell < tree_.payload(n).cells()) {
      cell = r.hint->cell;
      before = tree_.payload(n).coefficient(cell);
      if (!tree_.payload(n).record_in_cell(cell, r.radiance, r.hint->cached_radiance))
        return reject();
    } else {
      n = tree_.locate(r.position).leaf;
      if (config_.harmonics) {  // the snapshot follows the changed cell (refresh_leaf)
        cell = cell_of_direction(r.direction, tree_.payload(n).shape());
        before = tree_.payload(n).coefficient(cell);
      }
      if (!tree_.payload(n).template record<Order>(r.direction, r.radiance)) return reject();
    }
    if (r.residual2) tree_.payload(n).record_residual(*r.residual2);
    if (r.policy) {
      tree_.payload(n).record_policy(*r.policy, config_.policy);
      tree_.payload(n).update_choice(config_.policy);
    }
    accepted(n, cell, Spectrum(tree_.payload(n).coefficient(cell) - before));
    return true;
  }
  template <cv_order Order>
  bool record(const glm::vec3& x, const glm::vec3& w, const Spectrum& L) {
    return record<Order>(cache_record<Spectrum>{x, w, L});
  }
  // The hint a query at (x, ω) would give (x clamped into the bounds, counted), for a record of
  // a direction no distribution drew (staged learning needs one: recorder.hpp); none for a
  // position or direction record() would reject.
  template <cv_order Order>
  std::optional<record_hint<Spectrum>> hint(const glm::vec3& x, const glm::vec3& w) const {
    if (!finite_position(x) || !leaf_cache::valid_direction(w)) return std::nullopt;
    const leaf_view<Spectrum> l = view(x);
    const glm::vec2 st = direction_to_st(w);
    return record_hint<Spectrum>{l.node(), l.shape(), cell_of(st, l.shape()),
                                 l.template cached_radiance_at<Order>(st)};
  }

  // Counts a record refused before it reached the cache (e.g. a non-finite L in finish()).
  void count_rejected() { ++rejected_; }

  radiance_cache_stats stats() const {
    radiance_cache_stats s;
    s.depth = tree_.max_depth();
    s.nodes = tree_.node_count();
    s.leaves = tree_.leaf_count();
    tree_.for_each_leaf([&](index, const leaf_cache& c) { s.cells += c.cells(); });
    s.bytes = bytes();
#ifndef NDEBUG
    std::size_t recount = 0;
    tree_.for_each_leaf([&](index, const leaf_cache& c) { recount += c.heap_bytes(); });
    assert(recount == leaf_heap_bytes_);
#endif
    s.records = records_;
    s.splits = splits_;
    s.refused_depth = refused_depth_;
    s.refused_budget = refused_budget_;
    s.rejected_records = rejected_;
    s.stale_records = stale_;
    s.outside_points = tree_.outside_points();
    s.stages = stages_;
    return s;
  }

  // Bytes of every allocation: the octree's two arrays and each leaf's cells, O(1): the
  // leaves' share is kept up to date by every split (stats() checks it against a recount).
  std::size_t bytes() const {
    return sizeof(*this) + tree_.bytes() + leaf_heap_bytes_ + snapshot_.bytes();
  }

 private:
  template <typename S, typename E>
  friend stage_summary merge_stage(radiance_cache<S>&, std::vector<staged_recorder<S>>&, unsigned,
                                   E&&);

  // Staged learning: merge_stage's steps (recorder.hpp). apply_to_leaf adds one record to leaf n's
  // cell without refining and without counting, and defers the leaf's PDF-tree update to
  // flush_leaf(n) (one pass for all of its records); records to different leaves may be applied
  // concurrently. The caller then counts them with count_records() and calls refine_if_due()
  // per leaf, which flushes first if the caller has not.
  // A record whose leaf has split since its query (kept across a stage boundary), or whose
  // node or cell does not exist, is not applied: apply_to_leaf returns `stale` (counted by
  // count_records). Then finish_stage() rebuilds the snapshot.
  enum class apply_result { applied, rejected, stale };
  apply_result apply_to_leaf(index n, std::uint32_t cell, const Spectrum& L, const Spectrum& g,
                             float r2, const policy_sample& policy) {
    if (!(n < tree_.node_count()) || !tree_.is_leaf(n)) return apply_result::stale;
    leaf_cache& c = tree_.payload(n);
    if (!(cell < c.cells())) return apply_result::stale;
    if (!c.record_in_cell(cell, L, g, true)) return apply_result::rejected;
    c.record_residual(r2);
    if (policy.valid()) c.record_policy(policy, config_.policy);
    return apply_result::applied;
  }
  // A hint that apply_to_leaf(n, cell, ...) follows (the merge prefetches a few records ahead).
  void prefetch_record(index n, std::uint32_t cell) const {
    if (n < tree_.node_count() && tree_.is_leaf(n)) tree_.payload(n).prefetch_cell(cell);
  }
  void count_records(std::uint64_t accepted, std::uint64_t rejected, std::uint64_t stale = 0) {
    records_ += accepted;
    rejected_ += rejected;
    stale_ += stale;
  }
  // (and chooses the leaf's vertex policy for the next stage)
  void flush_leaf(index n) {
    if (!(n < tree_.node_count() && tree_.is_leaf(n))) return;
    tree_.payload(n).flush_pdf();
    tree_.payload(n).update_choice(config_.policy);
  }
  void refine_if_due(index n) {
    if (!(n < tree_.node_count() && tree_.is_leaf(n))) return;
    flush_leaf(n);
    maybe_refine(n);
  }
  // The stage boundary's last step: the snapshot is rebuilt from the leaves (O(nodes)).
  void finish_stage() {
    snapshot_.rebuild(tree_, config_.harmonics);
    ++stages_;
  }

  // §4.3: the root starts with 2 zero cells and samples uniformly until it refines.
  static leaf_cache root_cache() {
    leaf_cache c({2, 1});
    c.force_uniform_pdf(true);
    return c;
  }
  static bool finite_position(const glm::vec3& x) {
    return std::isfinite(x.x) && std::isfinite(x.y) && std::isfinite(x.z);
  }
  bool reject() {
    ++rejected_;
    return false;
  }
  // After a record changed cell `cell` of leaf n by `change`.
  void accepted(index n, std::uint32_t cell, const Spectrum& change) {
    ++records_;
    if (maybe_refine(n))
      snapshot_.rebuild(tree_, config_.harmonics);
    else
      snapshot_.refresh_leaf(tree_, n, cell, change);
  }

  // §4.3-4.4: refine leaf n if its mean counter reached T (and the root's PDF is positive).
  // True if it split (the snapshot is then out of date).
  bool maybe_refine(index n) {
    const leaf_cache& c = tree_.payload(n);
    // mean counter ≥ T, without a division on this per-record path
    if (double(c.counter_sum()) < config_.threshold * double(c.cells())) return false;
    // The root is blocked until both of its cells have q > 0 (then every PDF below is > 0).
    if (n == tree_type::root && !c.pdf_coefficients_positive()) return false;
    if (tree_.depth(n) >= config_.max_depth) {
      ++refused_depth_;
      return false;
    }
    // Predicted allocations after the split: 8 refined copies replace this cache, 8 nodes
    // and 7 payload slots are added (growing the arrays by our own policy, so it is exact).
    const bool directional = tree_.depth(n) < config_.max_directional_depth;
    const grid_shape fine = config_.shape_at(tree_.depth(n) + 1);
    const std::size_t cache_bytes = leaf_cache::heap_bytes_for(fine);
    const std::size_t nodes_needed = tree_.node_count() + 8, leaves_needed = tree_.leaf_count() + 7;
    const std::size_t node_cap = grown(tree_.node_capacity(), nodes_needed);
    const std::size_t leaf_cap = grown(tree_.payload_capacity(), leaves_needed);
    // the octree's arrays and the snapshot's, which follows their capacities
    const std::size_t arrays_now = tree_.bytes() + snapshot_.bytes();
    // (and the snapshot's grid, which grows when the split makes the tree deeper)
    const std::uint32_t depth_after = std::max(tree_.max_depth(), tree_.depth(n) + 1);
    const std::size_t arrays_after =
        node_cap * (sizeof(typename tree_type::node) +
                    cache_snapshot<Spectrum>::bytes_per_node(config_.harmonics)) +
        leaf_cap *
            (sizeof(leaf_cache) + cache_snapshot<Spectrum>::bytes_per_leaf(config_.harmonics)) +
        cache_snapshot<Spectrum>::grid_bytes_for(depth_after) +
        snapshot_.integral_bytes_with(fine);  // the cell integrals (harmonics)
    const std::size_t after =
        bytes() - c.heap_bytes() + 8 * cache_bytes + arrays_after - arrays_now;
    // The refined parent exists next to its 8 copies for a moment: count that peak too.
    const std::size_t peak = after + cache_bytes + 8 * sizeof(leaf_cache);
    if (peak > config_.memory_budget) {
      ++refused_budget_;
      return false;
    }
    tree_.reserve(node_cap, leaf_cap);  // may move the payloads: look the leaf up again
    leaf_cache& refined = tree_.payload(n);
    const std::size_t coarse_bytes = refined.heap_bytes();
    if (directional) refined.refine();
    refined.divide_counters(directional ? 32 : 8);
    refined.force_uniform_pdf(false);  // the copies' PDFs inherit ≥ T records: use them
    tree_.split(n, [](const leaf_cache& parent, std::uint32_t) { return parent; });
    leaf_heap_bytes_ += 8 * cache_bytes - coarse_bytes;
    ++splits_;
    return true;
  }

  // Capacity after growing to hold `needed`: ×1.5, at least `needed`.
  static std::size_t grown(std::size_t capacity, std::size_t needed) {
    if (needed <= capacity) return capacity;
    const std::size_t g = capacity + capacity / 2;
    return g > needed ? g : needed;
  }

  radiance_cache_config config_;
  tree_type tree_;
  std::uint64_t records_ = 0, splits_ = 0, refused_depth_ = 0, refused_budget_ = 0, rejected_ = 0;
  std::uint64_t stale_ = 0, stages_ = 0;
  std::size_t leaf_heap_bytes_ = 0;  // Σ heap_bytes() over the leaves
  cache_snapshot<Spectrum> snapshot_;
};

}  // namespace smc
