// One leaf's directional radiance cache (§4.1-§4.2; method.md, "Directional cache").
//
// W × H cells over the (s, t) grid of direction.hpp. Each cell k holds
//   c_k : a spectrum coefficient of the B-spline control variate g̃ (bspline_grid),
//   q_k : a scalar PDF coefficient ≥ 0, a leaf of a partial_sum_tree,
//   C_k : a record counter.
// Queries: sample(u) → (ω, pdf), pdf(ω), cached_radiance(ω) = g̃(ω), mean() = G.
// The leaf also learns the second moment of its estimators' residuals (record_residual), which
// roulette and splitting read (splitting.hpp), and the moments of its vertex policy
// (record_policy, update_choice: vertex_policy.hpp).
//
// record(ω, L), exactly as method.md, "Directional cache":
//   1. g̃ = the control variate in use at ω, evaluated before the update (bilinear for cv2,
//      c_k for cv1, 0 for cv0, so that q then learns |L|);
//   2. r = mean over channels of |L - g̃|;
//   3. q_k += (r - q_k)/(n + 1),  c_k += (L - c_k)/(n + 1),  C_k += 1, with n = min(C_k, W)
//      (the paper's weights 1/(C+1) and C/(C+1) up to the learning window W = 2^14 records;
//      beyond it an exponential moving average, because a float average cannot resolve the
//      increment of a record within 2^-24·C of the mean: docs/method.md, "Directional cache").
// Negative finite L is a legitimate record (a deeper vertex's control-variate estimate) and is
// averaged in unclamped; q uses |L - g̃| ≥ 0. A record with a non-finite L, or a zero or
// non-finite direction, is rejected, counted (rejected_records()) and changes nothing: the
// cache never holds NaN or Inf. r is capped at max_pdf_coefficient so partial sums stay finite.
//
// The PDF (is1): p(ω) = q_k / Σq · (W·H / 4π) in cell k, sampled by descending the tree.
// The cache samples and reports the uniform density 1/4π while any q_k is 0 (so also at
// Σq = 0), which keeps p > 0 wherever f - g may be non-zero (the count of zero cells is kept
// in O(1)), and while force_uniform_pdf(true) is set (radiance_cache: the unrefined root).
#pragma once

#include "smc/bspline_grid.hpp"
#include "smc/direction.hpp"
#include "smc/partial_sum_tree.hpp"
#include "smc/spectrum.hpp"
#include "smc/vertex_policy.hpp"

#include <algorithm>
#include <cassert>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

namespace smc {

template <typename Spectrum = glm::vec3>
class directional_cache {
 public:
  using spectrum = Spectrum;
  using scalar = scalar_of<Spectrum>;
  using traits = spectrum_traits<Spectrum>;
  using pdf_tree = partial_sum_tree<scalar>;
  using counter_type = std::uint32_t;

  // Records after which the running averages become exponential moving averages.
  static constexpr counter_type learning_window = counter_type(1) << 14;
  // Cap on a PDF sample r: 2^32 cells of this value still sum to a finite number.
  static constexpr scalar max_pdf_coefficient =
      std::numeric_limits<scalar>::max() / scalar(4294967296.0);

  struct sample_result {
    glm::vec3 direction;  // unit trace direction ω_i
    glm::vec2 st;         // its (s, t), for cached_radiance_at() without a second atan2
    float pdf;            // density in solid angle, > 0
    std::uint32_t cell;   // cell the direction was drawn in
  };

  explicit directional_cache(grid_shape shape = {2, 1}) { reset(shape); }

  // All cells zero (c = 0, q = 0, C = 0).
  void reset(grid_shape shape) {
    grid_.reset(shape);
    tree_.resize(shape.cells());
    counters_.assign(shape.cells(), 0);
    counter_sum_ = 0;
    zero_q_cells_ = shape.cells();
  }

  // A cache from stored cells (serialize.hpp): row-major c, q and C of shape.cells() each.
  // Throws std::invalid_argument on a size mismatch, a non-finite value or a negative q.
  static directional_cache from_cells(grid_shape shape, const std::vector<Spectrum>& c,
                                      const std::vector<scalar>& q,
                                      const std::vector<counter_type>& counts, bool force_uniform) {
    if (shape.width == 0 || shape.height == 0 || c.size() != shape.cells() ||
        q.size() != shape.cells() || counts.size() != shape.cells())
      throw std::invalid_argument("smc::directional_cache: cell arrays do not match the shape");
    directional_cache d(shape);
    for (std::uint32_t k = 0; k < shape.cells(); ++k) {
      if (!is_finite(c[k]) || !std::isfinite(q[k]) || !(q[k] >= scalar(0)) ||
          !(q[k] <= max_pdf_coefficient))
        throw std::invalid_argument(
            "smc::directional_cache: a stored cell is non-finite or has q < 0");
      d.grid_.set(k, c[k]);
      d.counters_[k] = counts[k];
      d.counter_sum_ += counts[k];
    }
    d.grid_.rebuild_sums();
    d.tree_.assign(q);
    d.zero_q_cells_ = 0;
    for (std::uint32_t k = 0; k < shape.cells(); ++k) d.zero_q_cells_ += !(q[k] > scalar(0));
    d.force_uniform_ = force_uniform;
    return d;
  }

  grid_shape shape() const { return grid_.shape(); }
  std::uint32_t cells() const { return grid_.size(); }
  const bspline_grid<Spectrum>& control_variate() const { return grid_; }
  const pdf_tree& pdf_coefficients() const { return tree_; }
  const Spectrum& coefficient(std::uint32_t k) const { return grid_.coefficient(k); }
  scalar pdf_coefficient(std::uint32_t k) const { return tree_.leaf(k); }
  counter_type counter(std::uint32_t k) const { return counters_[k]; }

  // Σ C_k and its mean over cells, O(1) (the refinement criterion, §4.4).
  std::uint64_t counter_sum() const { return counter_sum_; }
  double mean_counter() const { return double(counter_sum_) / double(cells()); }
  // Records refused for a non-finite radiance or direction.
  std::uint64_t rejected_records() const { return rejected_; }
  // True while sampling is uniform: some q_k is 0, or uniform sampling is forced.
  bool uses_uniform_pdf() const { return force_uniform_ || zero_q_cells_ != 0; }
  // True when every q_k > 0.
  bool pdf_coefficients_positive() const { return zero_q_cells_ == 0; }
  // Forces uniform sampling whatever q holds (the octree's unrefined root, §4.3: "the PDF is
  // not relevant at this stage"; a PDF learned from a handful of records would give huge
  // weights). Copies keep the flag; radiance_cache clears it on the copies of a split.
  void force_uniform_pdf(bool force) { force_uniform_ = force; }
  bool forced_uniform_pdf() const { return force_uniform_; }

  // G: the integral of g̃/4π over the sphere, i.e. the mean coefficient (§4.1).
  Spectrum mean() const { return grid_.mean(); }

  // g̃(ω) for the given control-variate order (default: the paper's order 1).
  template <cv_order Order = cv_order::linear>
  Spectrum cached_radiance(const glm::vec3& w) const {
    return cached_radiance_at<Order>(direction_to_st(w));
  }
  // g̃ at (s, t), e.g. sample_result::st.
  template <cv_order Order = cv_order::linear>
  Spectrum cached_radiance_at(const glm::vec2& st) const {
    return grid_.template evaluate<Order>(st);
  }

  // Density of sample() in solid angle at a direction, and in cell k.
  float pdf(const glm::vec3& w) const { return cell_pdf(cell_of_direction(w, shape())); }
  float cell_pdf(std::uint32_t k) const {
    return cell_pdf_of(tree_, shape(), uses_uniform_pdf(), k);
  }

  // Draws ω with density pdf(ω) from u ∈ [0, 1)³: u.x picks the cell through the tree, (u.y,
  // u.z) place (s, t) inside it at full precision.
  sample_result sample(const glm::vec3& u) const {
    return sample_of(tree_, shape(), uses_uniform_pdf(), u);
  }

  // The two functions above on a leaf's raw parts (also used by the query snapshot). The
  // density is the probability the tree draws the cell with (≈ q_k/Σq, partial_sum_tree).
  static float cell_pdf_of(const pdf_tree& q, grid_shape shape, bool uniform, std::uint32_t k) {
    if (uniform) return inv_four_pi;
    return float(q.probability(k)) * float(shape.cells()) * inv_four_pi;
  }
  static sample_result sample_of(const pdf_tree& q, grid_shape shape, bool uniform,
                                 const glm::vec3& u) {
    const auto pick = uniform ? q.sample_uniform(scalar(u.x)) : q.sample(scalar(u.x));
    const float pdf =
        uniform ? inv_four_pi : float(pick.probability) * float(shape.cells()) * inv_four_pi;
    const glm::vec2 st = sample_cell_st(pick.leaf, shape, {u.y, u.z});
    return {st_to_direction(st), st, pdf, pick.leaf};
  }

  // Adds a record L in direction w (method.md, "Directional cache"); false (and counted) when
  // rejected.
  template <cv_order Order = cv_order::linear>
  bool record(const glm::vec3& w, const Spectrum& L) {
    if (!is_finite(L) || !valid_direction(w)) return reject();
    const glm::vec2 st = direction_to_st(w);
    return record_in_cell(cell_of(st, shape()), L, grid_.template evaluate<Order>(st));
  }

  // Asks the memory system for what record_in_cell(k, ...) will touch (a hint; no effect on
  // results): the merge of a stage calls it a few records ahead.
  void prefetch_cell(std::uint32_t k) const {
#if defined(__GNUC__) || defined(__clang__)
    if (k >= cells()) return;
    __builtin_prefetch(&grid_.coefficient(k), 1);
    __builtin_prefetch(&counters_[k], 1);
    tree_.prefetch_leaf(k);
#else
    (void)k;
#endif
  }

  // Adds a record to cell k with the control-variate value g already evaluated (e.g. the g̃
  // an estimator computed at query time, to save a second evaluation). With defer_pdf the
  // PDF tree's sums wait for flush_pdf() (a batch of records, e.g. one leaf's in a merge);
  // sample() and pdf() must not be called in between.
  bool record_in_cell(std::uint32_t k, const Spectrum& L, const Spectrum& g,
                      bool defer_pdf = false) {
    assert(k < cells());
    if (!is_finite(L) || !is_finite(g)) return reject();
    const counter_type C = counters_[k];
    const counter_type n = C < learning_window ? C : learning_window;
    // Step 2-3: running averages c += (L - c)/(n+1), q += (r - q)/(n+1), in the storage
    // precision; in double only when that overflowed (|L|, |c| near the largest float).
    const scalar weight = scalar(1) / (scalar(n) + scalar(1));
    const scalar q_old = tree_.leaf(k);
    scalar r = scalar(0);
    for (int ch = 0; ch < traits::channels; ++ch)
      r += std::abs(traits::get(L, ch) - traits::get(g, ch));
    r /= scalar(traits::channels);
    const Spectrum c_old = grid_.coefficient(k);
    Spectrum c = c_old + (L - c_old) * weight;
    scalar q_new = q_old + (r - q_old) * weight;
    if (!(r <= max_pdf_coefficient) || !is_finite(c)) {
      const double w = 1.0 / (double(n) + 1.0);
      const double rd = std::min(mean_abs_difference(L, g), double(max_pdf_coefficient));
      q_new = scalar(double(q_old) + (rd - double(q_old)) * w);
      for (int ch = 0; ch < traits::channels; ++ch) {
        const double old = double(traits::get(c_old, ch));
        traits::set(c, ch, scalar(old + (double(traits::get(L, ch)) - old) * w));
      }
    }
    grid_.set(k, c);
    set_q(k, q_new, defer_pdf);
    if (C != std::numeric_limits<counter_type>::max()) {
      counters_[k] = C + 1;
      ++counter_sum_;
    }
    return true;
  }

  // Brings the PDF tree up to date after record_in_cell(..., defer_pdf = true).
  void flush_pdf() { tree_.flush(); }

  // The residual second moment its estimators reported (recorder.hpp), a running mean over the
  // same learning window; 0 before the first report.
  float residual_second_moment() const { return residual_m2_; }
  std::uint32_t residual_count() const { return residual_count_; }
  // Adds one squared residual (finite, ≥ 0; anything else is ignored).
  void record_residual(float r2) {
    if (!(r2 >= 0.0f) || !(r2 <= std::numeric_limits<float>::max())) return;
    const std::uint32_t n = residual_count_ < learning_window ? residual_count_ : learning_window;
    residual_m2_ += (r2 - residual_m2_) / float(n + 1);
    if (residual_count_ != std::numeric_limits<std::uint32_t>::max()) ++residual_count_;
  }
  // The vertex policy: one estimate's terms, and the choice for the next stage from them.
  void record_policy(const policy_sample& s, const vertex_policy_config& cfg) {
    policy_.add(s, cfg.window);
  }
  void update_choice(const vertex_policy_config& cfg) { choice_ = policy_.choose(choice_, cfg); }
  const policy_moments& policy() const { return policy_; }
  const vertex_choice& choice() const { return choice_; }
  void set_policy(const policy_moments& m, const vertex_choice& c) {
    policy_ = m;
    choice_ = c;
  }
  void set_residual_moment(float m2, std::uint32_t count) {
    residual_m2_ = m2 >= 0.0f && std::isfinite(m2) ? m2 : 0.0f;
    residual_count_ = count;
  }

  // 2W × 2H, each cell's c, q and C copied into its four sub-cells: mean() and pdf(ω) as a
  // function of ω are unchanged; the counter sum is multiplied by 4, its mean unchanged.
  void refine() {
    const grid_shape old = shape();
    std::vector<scalar> q(std::size_t(old.cells()) * 4);
    std::vector<counter_type> counts(q.size());
    const std::uint32_t fine_w = 2 * old.width;
    for (std::uint32_t j = 0; j < 2 * old.height; ++j)
      for (std::uint32_t i = 0; i < fine_w; ++i) {
        const std::uint32_t parent = (j / 2) * old.width + i / 2;
        q[j * fine_w + i] = tree_.leaf(parent);
        counts[j * fine_w + i] = counters_[parent];
      }
    grid_.refine();
    tree_.resize(grid_.size());
    tree_.assign(q);
    counters_.swap(counts);
    counter_sum_ *= 4;
    zero_q_cells_ *= 4;
  }

  // C_k ← max(1, ⌊C_k / d⌋) for every cell (d = 32 after a split, §4.3): old data keep some
  // weight, and no counter is 0 afterwards.
  void divide_counters(counter_type d) {
    assert(d >= 1);
    counter_sum_ = 0;
    for (auto& C : counters_) {
      C = std::max<counter_type>(1, C / std::max<counter_type>(d, 1));
      counter_sum_ += C;
    }
    residual_count_ = residual_count_ / std::max<counter_type>(d, 1);
    policy_.divide_count(d);
  }

  // Bytes of the allocations behind this cache (capacities), with and without the object.
  std::size_t heap_bytes() const {
    return grid_.bytes() + tree_.bytes() + counters_.capacity() * sizeof(counter_type);
  }
  std::size_t bytes() const { return sizeof(*this) + heap_bytes(); }
  // heap_bytes() of a freshly allocated cache of that shape.
  static std::size_t heap_bytes_for(grid_shape shape) {
    const std::size_t n = shape.cells();
    return n * (sizeof(Spectrum) + sizeof(counter_type)) + pdf_tree::bytes_for(shape.cells());
  }

  // A direction a record may carry: finite and non-zero (direction_to_st normalises it).
  static bool valid_direction(const glm::vec3& w) {
    const float len2 = glm::dot(w, w);
    return len2 > 0.0f && std::isfinite(len2);
  }

 private:
  bool reject() {
    ++rejected_;
    return false;
  }
  void set_q(std::uint32_t k, scalar q, bool defer = false) {
    const bool was_zero = !(tree_.leaf(k) > scalar(0));
    if (defer)
      tree_.set_deferred(k, q);
    else
      tree_.set(k, q);
    const bool is_zero = !(tree_.leaf(k) > scalar(0));
    zero_q_cells_ += std::uint32_t(is_zero) - std::uint32_t(was_zero);
  }

  bspline_grid<Spectrum> grid_;
  pdf_tree tree_;
  std::vector<counter_type> counters_;
  std::uint64_t counter_sum_ = 0;
  std::uint64_t rejected_ = 0;
  std::uint32_t zero_q_cells_ = 0;
  float residual_m2_ = 0.0f;
  std::uint32_t residual_count_ = 0;
  policy_moments policy_;
  vertex_choice choice_;
  bool force_uniform_ = false;
};

}  // namespace smc
