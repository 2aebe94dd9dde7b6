// Tree of partial sums for sampling a discrete distribution in O(log N) (§4.2, [Vea97]).
//
// Layout (one flat array per level kind, no per-node objects):
//   leaves  : the N values, padded with zeros to P·B entries, P = a power of two;
//   sums    : a complete binary tree over P buckets of B consecutive leaves, heap-ordered
//             from index 1 (root) with children 2n and 2n+1; sums[P + b] is bucket b's sum.
// With B = 1 this is the paper's complete binary tree of 2N - 1 partial sums (the leaves are
// then the lowest level). B > 1 replaces the lowest log2(B) levels by a short branch-free
// scan of one cache-friendly bucket and stores (N/B) internal sums instead of N: the
// default B = 4 costs 1.5 values per leaf instead of 2. A non-power-of-two N is padded with
// zero leaves, which are never sampled.
//
// Every parent is recomputed from its children on each write (no accumulated drift).
// Values must be finite and ≥ 0 (asserted); in release builds anything else is stored as 0.
// Total 0: sample() and probability() fall back to the uniform distribution over the N leaves
// (method.md §4 decision: sample uniformly whenever Σq = 0).
#pragma once

#include <cassert>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

namespace smc {

template <typename T = float, std::uint32_t B = 4>
class partial_sum_tree {
  static_assert(std::is_floating_point_v<T>, "partial_sum_tree holds floating-point values");
  static_assert(B >= 1 && (B & (B - 1)) == 0, "bucket size must be a power of two");

 public:
  using value_type = T;
  static constexpr std::uint32_t bucket_size = B;

  // The leaf drawn by sample() and u remapped to [0, 1) inside it, for reuse.
  struct sample_result {
    std::uint32_t leaf;
    T remapped_u;
  };

  partial_sum_tree() : partial_sum_tree(1) {}
  explicit partial_sum_tree(std::uint32_t n) { resize(n); }

  // Resets to n zero leaves (n ≥ 1).
  void resize(std::uint32_t n) {
    assert(n >= 1);
    n_ = n < 1 ? 1 : n;
    buckets_ = 1;
    while (std::uint64_t(buckets_) * B < n_) buckets_ *= 2;
    leaves_.assign(std::size_t(buckets_) * B, T(0));
    sums_.assign(std::size_t(buckets_) * 2, T(0));
  }

  std::uint32_t size() const { return n_; }
  T leaf(std::uint32_t i) const {
    assert(i < n_);
    return leaves_[i];
  }
  const T* leaves() const { return leaves_.data(); }

  // Σ of all leaves, O(1).
  T total() const { return sums_[1]; }

  // Sets leaf i in O(B + log N).
  void set(std::uint32_t i, T value) {
    assert(i < n_);
    assert(std::isfinite(value) && value >= T(0));
    leaves_[i] = (value >= T(0) && value <= std::numeric_limits<T>::max()) ? value : T(0);
    std::uint32_t node = buckets_ + i / B;
    const T* bucket = &leaves_[std::size_t(i / B) * B];
    T s = T(0);
    for (std::uint32_t k = 0; k < B; ++k) s += bucket[k];
    sums_[node] = s;
    for (node >>= 1; node >= 1; node >>= 1) sums_[node] = sums_[2 * node] + sums_[2 * node + 1];
  }

  void add(std::uint32_t i, T delta) { set(i, leaves_[i] + delta); }

  // Replaces all leaves at once in O(N) (values.size() must equal size()).
  template <typename Range>
  void assign(const Range& values) {
    std::uint32_t i = 0;
    for (const auto& v : values) {
      assert(i < n_);
      leaves_[i++] = (v >= T(0) && v <= std::numeric_limits<T>::max()) ? T(v) : T(0);
    }
    assert(i == n_);
    rebuild();
  }

  // Recomputes every partial sum from the leaves.
  void rebuild() {
    for (std::uint32_t b = 0; b < buckets_; ++b) {
      T s = T(0);
      for (std::uint32_t k = 0; k < B; ++k) s += leaves_[std::size_t(b) * B + k];
      sums_[buckets_ + b] = s;
    }
    for (std::uint32_t node = buckets_ - 1; node >= 1; --node)
      sums_[node] = sums_[2 * node] + sums_[2 * node + 1];
  }

  // Probability of leaf i: value / total (1/N at total 0).
  T probability(std::uint32_t i) const {
    assert(i < n_);
    const T tot = total();
    return tot > T(0) ? leaves_[i] / tot : T(1) / T(n_);
  }

  // Draws leaf i with probability(i) from u ∈ [0, 1), in O(log N) without data-dependent
  // branches: x = u·total, then descend, going right (and subtracting the left sum) when
  // x ≥ left. A subtree of sum 0 is never entered, even when rounding puts x on its edge.
  sample_result sample(T u) const {
    assert(u >= T(0) && u < T(1));
    const T tot = total();
    if (!(tot > T(0))) return sample_uniform(u);
    T x = u * tot;
    std::uint32_t node = 1;
    while (node < buckets_) {
      const T left = sums_[2 * node], right = sums_[2 * node + 1];
      const bool go_right = (x >= left) & (right > T(0));
      x -= go_right ? left : T(0);
      node = 2 * node + std::uint32_t(go_right);
    }
    // Inside the bucket: the last positive leaf whose prefix is ≤ x.
    const std::uint32_t first = (node - buckets_) * B;
    const T* bucket = &leaves_[first];
    std::uint32_t chosen = 0;
    T base = T(0), prefix = T(0);
    for (std::uint32_t k = 0; k < B; ++k) {
      const bool take = (bucket[k] > T(0)) & (prefix <= x);
      chosen = take ? k : chosen;
      base = take ? prefix : base;
      prefix += bucket[k];
    }
    const T value = bucket[chosen];
    assert(first + chosen < n_);
    return {first + chosen, clamp_unit((x - base) / value)};
  }

  // Draws leaf i with probability 1/N whatever the values (the total-0 fallback).
  sample_result sample_uniform(T u) const {
    const T x = u * T(n_);
    std::uint32_t i = x > T(0) ? std::uint32_t(x) : 0u;
    i = i < n_ ? i : n_ - 1;
    return {i, clamp_unit(x - T(i))};
  }

  // Bytes held by the arrays (their capacities).
  std::size_t bytes() const { return (leaves_.capacity() + sums_.capacity()) * sizeof(T); }

 private:
  static constexpr T one_below_one() { return T(1) - std::numeric_limits<T>::epsilon() / T(2); }

  static T clamp_unit(T r) { return r > T(0) ? (r < one_below_one() ? r : one_below_one()) : T(0); }

  std::uint32_t n_ = 1;
  std::uint32_t buckets_ = 1;  // P, a power of two
  std::vector<T> leaves_;      // P·B
  std::vector<T> sums_;        // 2P; [0] unused, [1] root, [P, 2P) bucket sums
};

}  // namespace smc
