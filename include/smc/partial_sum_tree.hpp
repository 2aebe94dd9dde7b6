// Tree of partial sums for sampling a discrete distribution in O(log N) (§4.2, [Vea97]).
//
// The paper stores a complete binary tree of 2N - 1 partial sums and descends it one level
// per random-number comparison. Sampling is latency-bound: every level waits for the load
// and the comparison of the level above. This tree is the same idea, made wider and flat:
//   leaves : the N values, in buckets of B (the last bucket padded with zeros);
//   level 0: the bucket sums;
//   level l ≥ 1: the nodes of level l-1 in groups of K, each group stored as the K inclusive
//            prefix sums of its members' totals; a level-l node's total is the last prefix of
//            its group. The top level is one group, whose last prefix is the total.
// A descent step compares x with a group's K prefixes at once (no data-dependent branch,
// vectorisable), so a draw costs ⌈log_K(N/B)⌉ steps plus one scan of B leaves instead of
// log2 N steps. K = 2, B = 1 is the paper's binary tree (with its leaves stored twice).
// Memory: N + (about 2N/B) values; the default K = 8, B = 4 uses about 1.6 values per leaf.
// bench/bench_directional.cpp measures K and B (docs/performance.md).
//
// Every prefix is recomputed from the stored totals below it on each write (no accumulated
// drift: the maintained total equals a from-scratch rebuild bit for bit). Values must be finite
// and ≥ 0 (asserted); in release builds anything else is stored as 0. At total 0, sample() and
// probability() fall back to the uniform distribution over the N leaves (method.md,
// "Directional cache": sample uniformly whenever Σq = 0).
//
// Exactness (method.md, "Partial-sum tree"): prefixes are sums rounded *up* (add_up), so every
// positive member gets a non-empty interval however small it is next to the prefix before it
// (with round-to-nearest, a leaf below half an ulp of that prefix would never be drawn), and a
// parent's interval always covers its children's. probability(i) is the measure of the set of
// x = u·total that the descent maps to leaf i, computed with the same arithmetic as sample()
// (a node's share of its parent's interval beyond its children's total goes to its last
// positive child, as in the descent), so the density the cache reports is the one it draws
// with, for every leaf with q > 0. Zero leaves are never drawn while the total is positive.
#pragma once

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>
#include <vector>

namespace smc {

template <typename T = float, std::uint32_t K = 8, std::uint32_t B = 4>
class partial_sum_tree {
  static_assert(std::is_floating_point_v<T>, "partial_sum_tree holds floating-point values");
  static_assert(K >= 2 && K <= 64, "fanout must be in [2, 64]");
  static_assert(B >= 1 && B <= 64, "bucket size must be in [1, 64]");

 public:
  using value_type = T;
  static constexpr std::uint32_t fanout = K;
  static constexpr std::uint32_t bucket_size = B;

  // The leaf drawn by sample() and the probability of drawing it (= probability(leaf)).
  struct sample_result {
    std::uint32_t leaf;
    T probability;
  };

  partial_sum_tree() : partial_sum_tree(1) {}
  explicit partial_sum_tree(std::uint32_t n) { resize(n); }

  // Resets to n zero leaves (n ≥ 1).
  void resize(std::uint32_t n) {
    assert(n >= 1);
    n_ = n < 1 ? 1 : n;
    const std::size_t size = layout(n_, offset_, &levels_);
    leaves_.assign(std::size_t((n_ + B - 1) / B) * B, T(0));
    sums_.assign(size, T(0));
    dirty_.assign(dirty_words(n_), 0);
    dirty_lo_ = ~std::uint32_t(0);
    dirty_hi_ = 0;
  }

  // bytes() of a freshly allocated tree of n leaves.
  static std::size_t bytes_for(std::uint32_t n) {
    std::uint32_t offsets[max_levels], levels = 0;
    const std::size_t sums = layout(n < 1 ? 1 : n, offsets, &levels);
    return (std::size_t((n + B - 1) / B) * B + sums) * sizeof(T) +
           dirty_words(n < 1 ? 1 : n) * sizeof(std::uint64_t);
  }

  std::uint32_t size() const { return n_; }
  T leaf(std::uint32_t i) const {
    assert(i < n_);
    return leaves_[i];
  }

  // Σ of all leaves, O(1).
  T total() const {
    assert(!pending());
    return sums_[offset_[levels_] + K - 1];
  }

  // Sets leaf i in O(B + K log_K N).
  void set(std::uint32_t i, T value) {
    assert(i < n_);
    assert(std::isfinite(value) && value >= T(0));
    leaves_[i] = sanitize(value);
    update_buckets(i / B, i / B + 1);
  }

  void add(std::uint32_t i, T delta) { set(i, leaves_[i] + delta); }

  // Sets leaf i and leaves the sums above it to flush(): the written buckets are marked in a
  // bitmap, and flush() rebuilds each group above them once, however many of its members
  // changed and wherever they are: a batch spanning at most 8·K buckets in one sweep of that
  // span, a wider one in about min(w·K·levels, N) additions for w writes (plus a scan of the
  // bitmap's words per level), instead of w serial chains. Until flush(), sample(),
  // probability() and total() must not be called (asserted).
  void set_deferred(std::uint32_t i, T value) {
    assert(i < n_);
    assert(std::isfinite(value) && value >= T(0));
    leaves_[i] = sanitize(value);
    const std::uint32_t b = i / B, w = b / 64;
    dirty_[w] |= std::uint64_t(1) << (b % 64);
    dirty_lo_ = w < dirty_lo_ ? w : dirty_lo_;
    dirty_hi_ = w + 1 > dirty_hi_ ? w + 1 : dirty_hi_;
  }
  // Recomputes the sums above the leaves set since the last flush: the same arithmetic as
  // set(), so the tree is bit for bit what the writes one by one would have made.
  void flush() {
    if (!pending()) return;
    const std::uint32_t first = dirty_lo_ * 64 + lowest_bit(dirty_[dirty_lo_]),
                        last = (dirty_hi_ - 1) * 64 + highest_bit(dirty_[dirty_hi_ - 1]);
    if (last - first < 8 * K)
      update_buckets(first, last + 1);  // a narrow span (a small leaf's batch): one sweep
    else
      update_marked();
    for (std::uint32_t w = dirty_lo_; w < dirty_hi_; ++w) dirty_[w] = 0;
    dirty_lo_ = ~std::uint32_t(0);
    dirty_hi_ = 0;
    assert(std::all_of(dirty_.begin(), dirty_.end(), [](std::uint64_t w) { return w == 0; }));
  }
  bool pending() const { return dirty_lo_ < dirty_hi_; }

  // Replaces all leaves at once in O(N) (the range must hold size() values).
  template <typename Range>
  void assign(const Range& values) {
    std::uint32_t i = 0;
    for (const auto& v : values) {
      assert(i < n_);
      leaves_[i++] = sanitize(T(v));
    }
    assert(i == n_);
    rebuild();
  }

  // Recomputes every sum from the leaves, O(N).
  void rebuild() {
    const std::uint32_t buckets = std::uint32_t(leaves_.size() / B);
    for (std::uint32_t b = 0; b < buckets; ++b) sums_[b] = bucket_sum(b);
    std::uint32_t nodes = buckets;
    for (std::uint32_t l = 1; l <= levels_; ++l) {
      const std::uint32_t groups = (nodes + K - 1) / K;
      for (std::uint32_t g = 0; g < groups; ++g) rebuild_group(l, g, 0);
      nodes = groups;
    }
  }

  // Probability that sample() draws leaf i (1/N at total 0): O(levels), the same arithmetic
  // as the descent. ≈ value / total; > 0 for every positive leaf.
  T probability(std::uint32_t i) const {
    assert(i < n_);
    const T tot = total();
    if (!(tot > T(0))) return T(1) / T(n_);
    // the interval of the ancestor at each level, top-down: [lo, lo + span) in that level's x
    T span = tot;
    std::uint32_t path[max_levels];
    std::uint32_t node = i / B;
    for (std::uint32_t l = 1; l <= levels_; ++l) {
      path[l] = node;
      node /= K;
    }
    for (std::uint32_t l = levels_; l >= 1; --l) {
      const std::uint32_t member = path[l] % K;
      const T* prefix = &sums_[offset_[l] + std::size_t(path[l] / K) * K];
      span = member_span(prefix, member, span);
      if (!(span > T(0))) return T(0);
    }
    // inside the bucket: the same running prefix as the sampler's scan
    const std::uint32_t first = (i / B) * B, k = i - first;
    const T* bucket = &leaves_[first];
    if (!(bucket[k] > T(0))) return T(0);
    // the running prefix from bucket[0] (add_up(0, v) is v exactly: one step fewer)
    T start = k > 0 ? bucket[0] : T(0);
    for (std::uint32_t j = 1; j < k; ++j) start = add_up(start, bucket[j]);
    T end = k > 0 ? add_up(start, bucket[k]) : bucket[0];
    bool last = true;
    for (std::uint32_t j = k + 1; j < B; ++j) last = last && !(bucket[j] > T(0));
    if (last) end = span;  // the last positive leaf also takes the bucket's rounding surplus
    return (end - start) / tot;
  }

  // Draws leaf i with probability(i) from u ∈ [0, 1): x = u·total; in each group take the
  // first member whose inclusive prefix exceeds x (or, where rounding put x past the group's
  // total, its last positive member) and subtract the prefix before it. Returns the leaf and
  // its probability, computed on the way down.
  sample_result sample(T u) const {
    assert(u >= T(0) && u < T(1));
    const T tot = total();
    if (!(tot > T(0))) return sample_uniform(u);
    T x = u * tot, span = tot;
    std::uint32_t node = 0;
    for (std::uint32_t l = levels_; l >= 1; --l) {
      const T* prefix = &sums_[offset_[l] + std::size_t(node) * K];
      std::uint32_t c = 0;
      for (std::uint32_t k = 0; k < K; ++k) c += std::uint32_t(prefix[k] <= x);
      if (c >= K) c = last_positive_member(prefix);  // x rounded onto the group's total
      span = member_span(prefix, c, span);
      x -= c > 0 ? prefix[c - 1] : T(0);
      node = node * K + c;
    }
    // Inside bucket `node`: the last positive leaf whose prefix is ≤ x.
    const std::uint32_t first = node * B;
    const T* bucket = &leaves_[first];
    // leaf 0 is taken first whatever its value (x ≥ 0), and add_up(0, v) is v exactly
    std::uint32_t chosen = 0;
    T base = T(0), end = bucket[0], prefix = bucket[0];
    for (std::uint32_t k = 1; k < B; ++k) {
      const T next = add_up(prefix, bucket[k]);
      const bool take = (bucket[k] > T(0)) & (prefix <= x);
      chosen = take ? k : chosen;
      base = take ? prefix : base;
      end = take ? next : end;
      prefix = next;
    }
    if (!(end < prefix)) end = span;  // the last positive leaf takes the surplus
    assert(first + chosen < n_ && bucket[chosen] > T(0));
    return {first + chosen, (end - base) / tot};
  }

  // Draws leaf i with probability 1/N whatever the values (the total-0 fallback).
  sample_result sample_uniform(T u) const {
    const T x = u * T(n_);
    std::uint32_t i = x > T(0) ? std::uint32_t(x) : 0u;
    i = i < n_ ? i : n_ - 1;
    return {i, T(1) / T(n_)};
  }

  // A hint that set(i, ...) follows: the leaf's bucket and its bucket sum.
  void prefetch_leaf(std::uint32_t i) const {
#if defined(__GNUC__) || defined(__clang__)
    __builtin_prefetch(&leaves_[i], 1);
    __builtin_prefetch(&sums_[i / B], 1);
#else
    (void)i;
#endif
  }

  // Bytes held by the arrays (their capacities).
  std::size_t bytes() const {
    return (leaves_.capacity() + sums_.capacity()) * sizeof(T) +
           dirty_.capacity() * sizeof(std::uint64_t);
  }

 private:
  // Prefix levels for up to 2^32 leaves: ⌈32 / log2 K⌉, plus the bucket level and an end mark.
  static constexpr std::uint32_t log2_floor(std::uint32_t k) {
    return k < 2 ? 0 : 1 + log2_floor(k / 2);
  }
  static constexpr std::uint32_t max_levels = (32 + log2_floor(K) - 1) / log2_floor(K) + 3;

  // Offsets of the prefix levels for n leaves; returns the size of the sums array.
  static std::size_t layout(std::uint32_t n, std::uint32_t* offset, std::uint32_t* levels) {
    std::uint32_t nodes = (n + B - 1) / B;  // nodes at the current level
    std::size_t size = round_up(nodes);
    *levels = 0;
    do {  // at least one prefix level, so total() is always a prefix
      assert(*levels + 2 < max_levels);
      offset[++*levels] = std::uint32_t(size);
      nodes = (nodes + K - 1) / K;
      size += std::size_t(nodes) * K;
    } while (nodes > 1);
    offset[*levels + 1] = std::uint32_t(size);
    return size;
  }

  // a + b rounded up (a, b ≥ 0 finite): the exact sum is ≤ the result, and a positive b always
  // moves it (Fast2Sum gives the rounding error exactly, larger operand first).
  static T add_up(T a, T b) {
    const T hi = a > b ? a : b, lo = a > b ? b : a;
    const T s = hi + lo;
    return (s - hi < lo) ? next_up(s) : s;
  }
  // The next representable value above a finite s ≥ 0 (inline: std::nextafter is a call).
  static T next_up(T s) {
    using bits = std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>;
    static_assert(sizeof(bits) == sizeof(T), "IEEE-754 binary32 or binary64");
    bits b;
    std::memcpy(&b, &s, sizeof(T));
    b += 1;  // for s ≥ 0 the bit pattern increases with the value
    std::memcpy(&s, &b, sizeof(T));
    return s;
  }
  // The span a group member takes of its group's interval [0, span): its own width, and for
  // the group's last positive member also the rest up to span (the descent's fallback).
  static T member_span(const T* prefix, std::uint32_t c, T span) {
    const T lo = c > 0 ? prefix[c - 1] : T(0);
    if (!(prefix[c] > lo)) return T(0);
    return (prefix[c] < prefix[K - 1] ? prefix[c] : span) - lo;
  }
  static T sanitize(T v) { return (v >= T(0) && v <= std::numeric_limits<T>::max()) ? v : T(0); }
  static std::size_t round_up(std::uint32_t n) { return std::size_t((n + K - 1) / K) * K; }
  // Words of the bitmap of written buckets (set_deferred) for n leaves.
  static std::size_t dirty_words(std::uint32_t n) { return ((n + B - 1) / B + 63) / 64; }
  static std::uint32_t highest_bit(std::uint64_t bits) {
    assert(bits != 0);
#if defined(__GNUC__) || defined(__clang__)
    return 63u - std::uint32_t(__builtin_clzll(bits));
#else
    std::uint32_t k = 63;
    while (!(bits >> k)) --k;
    return k;
#endif
  }
  static std::uint32_t lowest_bit(std::uint64_t bits) {
    assert(bits != 0);
#if defined(__GNUC__) || defined(__clang__)
    return std::uint32_t(__builtin_ctzll(bits));
#else
    std::uint32_t k = 0;
    while (!(bits & 1)) bits >>= 1, ++k;
    return k;
#endif
  }

  T bucket_sum(std::uint32_t b) const {
    const T* v = &leaves_[std::size_t(b) * B];
    T s = v[0];  // add_up(0, v) is v exactly
    for (std::uint32_t k = 1; k < B; ++k) s = add_up(s, v[k]);
    return s;
  }
  // Nodes at level l (level 0: the buckets; level l ≥ 1: one per group).
  std::uint32_t nodes_at(std::uint32_t l) const {
    return l == 0 ? std::uint32_t(leaves_.size() / B) : (offset_[l + 1] - offset_[l]) / K;
  }
  // Recomputes the prefixes of group g at level l from member `from` on, from the totals of
  // its members at level l - 1 (a bucket sum, or the last prefix of a group).
  void rebuild_group(std::uint32_t l, std::uint32_t g, std::uint32_t from) {
    T* prefix = &sums_[offset_[l] + std::size_t(g) * K];
    const std::size_t stride = l == 1 ? 1 : K;
    const T* totals = l == 1 ? &sums_[0] : &sums_[offset_[l - 1] + K - 1];
    const std::uint32_t members = nodes_at(l - 1) - g * K;
    const std::uint32_t valid = members < K ? members : K;
    T run = from > 0 ? prefix[from - 1] : T(0);
    std::uint32_t k = from;
    for (; k < valid; ++k) prefix[k] = run = add_up(run, totals[(std::size_t(g) * K + k) * stride]);
    for (; k < K; ++k) prefix[k] = run;
  }
  // Recomputes the sums above buckets [lo, hi): their bucket sums, then on each level the
  // groups holding them, from the first changed member on.
  void update_buckets(std::uint32_t lo, std::uint32_t hi) {
    for (std::uint32_t b = lo; b < hi; ++b) sums_[b] = bucket_sum(b);
    for (std::uint32_t l = 1; l <= levels_; ++l) {
      const std::uint32_t g_lo = lo / K, g_hi = (hi - 1) / K + 1;
      for (std::uint32_t g = g_lo; g < g_hi; ++g) rebuild_group(l, g, g == g_lo ? lo % K : 0);
      lo = g_lo;
      hi = g_hi;
    }
  }
  // flush() of a wide span: the marked buckets' sums, then on each level the groups holding
  // marked nodes, each once. The marks move up in place (group g = node / K ≤ node: a bit is
  // written only at or behind the word being scanned); the last level's marks are cleared.
  void update_marked() {
    std::uint32_t lo = dirty_lo_, hi = dirty_hi_;
    for (std::uint32_t w = lo; w < hi; ++w)
      for (std::uint64_t bits = dirty_[w]; bits != 0; bits &= bits - 1) {
        const std::uint32_t b = w * 64 + lowest_bit(bits);
        sums_[b] = bucket_sum(b);
      }
    for (std::uint32_t l = 1; l <= levels_; ++l) {
      std::uint32_t last = ~std::uint32_t(0), next_lo = ~std::uint32_t(0), next_hi = 0;
      for (std::uint32_t w = lo; w < hi; ++w) {
        std::uint64_t bits = dirty_[w];
        dirty_[w] = 0;
        for (; bits != 0; bits &= bits - 1) {
          const std::uint32_t node = w * 64 + lowest_bit(bits), g = node / K;
          if (g == last) continue;
          rebuild_group(l, g, node % K);  // from its first changed member on
          last = g;
          dirty_[g / 64] |= std::uint64_t(1) << (g % 64);
          next_lo = g / 64 < next_lo ? g / 64 : next_lo;
          next_hi = g / 64 + 1;
        }
      }
      lo = next_lo;
      hi = next_hi;
    }
    for (std::uint32_t w = lo; w < hi; ++w) dirty_[w] = 0;
  }
  static std::uint32_t last_positive_member(const T* prefix) {
    std::uint32_t c = K - 1;
    while (c > 0 && !(prefix[c] > prefix[c - 1])) --c;
    return c;
  }

  std::uint32_t n_ = 1;
  std::uint32_t levels_ = 1;
  std::uint32_t offset_[max_levels] = {};  // start of prefix level l in sums_; [levels+1] = end
  std::vector<T> leaves_;                  // ⌈N/B⌉·B values
  std::vector<T> sums_;                    // bucket sums (padded to K), then the prefix levels
  std::vector<std::uint64_t> dirty_;       // one bit per bucket set_deferred since flush()
  std::uint32_t dirty_lo_ = ~std::uint32_t(0), dirty_hi_ = 0;  // the words of dirty_ in use
};

}  // namespace smc
