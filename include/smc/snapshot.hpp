// The query snapshot of a radiance cache: the flat arrays the hot path reads (§4.5 queries),
// rebuilt at every stage boundary and kept current by immediate records (radiance_cache).
//
//   child[n]  : node n's first child, or leaf_bit | slot for a leaf (4 bytes per node);
//   node[n]   : G of node n (a leaf's mean coefficient; an inner node's, the mean of its eight
//               children's: the volume average, children have equal volume) and its learned
//               residual moment (inner: the children's mean): what a ray's G' reads per knot;
//   leaf[slot]: one header per leaf: pointers to its coefficients and PDF tree, its shape, G,
//               polar values and the learned residual moment, so one query touches the header's
//               two cache lines and the cells it needs;
//   grid      : the nodes at depth D = min(deepest leaf, 5) (or the shallower leaves covering
//               them) on a dense 2^D × 2^D × 2^D grid, so that a point lookup starts at depth D
//               with one load instead of D dependent steps (at most 128 KB).
// A leaf_view is one vertex's lookup: it locates the leaf once, then answers any number of
// queries (sample, pdf, control variate, G): splitting and MIS reuse it.
//
// The snapshot holds pointers into the cache's leaves; it is valid while the cache is not
// refined, moved from or destroyed. radiance_cache rebuilds it whenever that happens. Its
// epoch counts the changes (a rebuild, an immediate record): a leaf_view remembers the epoch
// it was taken at, and current() says whether the state it reads is still the one it saw.
#pragma once

#include "smc/bspline_grid.hpp"
#include "smc/directional_cache.hpp"
#include "smc/octree.hpp"
#include "smc/spherical_harmonics.hpp"

#include <array>
#include <cassert>
#include <cstdint>
#include <vector>

namespace smc {

// A change counter that a copy or a move also advances: views of an object that was assigned
// to or moved from must not see their old value again (leaf_view::current()).
struct change_counter {
  std::uint64_t value = 0;
  change_counter() = default;
  change_counter(const change_counter& o) : value(o.value + 1) {}
  change_counter(change_counter&& o) noexcept : value(o.value + 1) { ++o.value; }
  change_counter& operator=(const change_counter& o) {
    value = (value > o.value ? value : o.value) + 1;
    return *this;
  }
  change_counter& operator=(change_counter&& o) noexcept {
    value = (value > o.value ? value : o.value) + 1;
    ++o.value;
    return *this;
  }
};

template <typename Spectrum>
struct leaf_header {
  using pdf_tree = typename directional_cache<Spectrum>::pdf_tree;
  const Spectrum* coefficients = nullptr;  // W × H, row-major
  const pdf_tree* pdf = nullptr;           // the q_k
  grid_shape shape{};
  std::uint32_t node = 0;  // the octree node of this leaf
  bool uniform = true;     // samples uniformly (directional_cache::uses_uniform_pdf)
  Spectrum mean{}, polar0{}, polar1{};
  float residual_m2 = 0.0f;          // the leaf's learned residual second moment
  std::uint32_t residual_count = 0;  // and how many residuals it has seen
  vertex_choice choice{};            // how its vertices use it this stage (vertex_policy.hpp)
  // P_lm ≈ ∫ c·Y_lm of the cell-constant radiance (spherical_harmonics.hpp) in the snapshot's
  // store, when the cache keeps them (radiance_cache_config::harmonics) and the shape is
  // tabulated; else nullptr
  Spectrum* harmonics = nullptr;
  std::uint32_t harmonic_updates = 0;  // incremental updates since the last projection

  // store: 16 spectra for the harmonics, or nullptr (none kept).
  // project: false keeps the store's values (already this leaf's projection).
  void assign(const directional_cache<Spectrum>& c, std::uint32_t n,
              const sh_cell_integrals* sh = nullptr, Spectrum* store = nullptr,
              bool project = true) {
    coefficients = c.control_variate().data();
    pdf = &c.pdf_coefficients();
    shape = c.shape();
    node = n;
    harmonics = sh && sh->shape() == shape ? store : nullptr;
    refresh(c, project ? sh : nullptr);
  }
  // The values one record can change (sh: the shape's cell integrals, or none).
  void refresh(const directional_cache<Spectrum>& c, const sh_cell_integrals* sh = nullptr) {
    refresh_values(c);
    harmonic_updates = 0;
    if (harmonics && sh) sh->project(coefficients, harmonics);
  }
  // The same after one record changed c_k by `change`: the projection moves by change·I_k,
  // O(16), and is recomputed after every cells() such updates (bounding its float drift; any
  // coefficients keep the harmonic form exact, so the drift only loosens the approximation).
  void refresh(const directional_cache<Spectrum>& c, const sh_cell_integrals* sh, std::uint32_t k,
               const Spectrum& change) {
    if (!(harmonics && sh && ++harmonic_updates < shape.cells())) return refresh(c, sh);
    refresh_values(c);
    const float* I = sh->cell(k);
    for (int i = 0; i < sh_terms; ++i) harmonics[i] = harmonics[i] + scale(change, I[i]);
  }

 private:
  void refresh_values(const directional_cache<Spectrum>& c) {
    uniform = c.uses_uniform_pdf();
    mean = c.mean();
    polar0 = c.control_variate().polar_value(0);
    polar1 = c.control_variate().polar_value(1);
    residual_m2 = c.residual_second_moment();
    residual_count = c.residual_count();
    choice = c.choice();
  }
};

// One leaf, located once: the cache's own quantities at a vertex (its PDF alone, without a
// strategy's mixture: that is vertex_distribution).
template <typename Spectrum>
class leaf_view {
 public:
  using spectrum = Spectrum;
  using scalar = scalar_of<Spectrum>;

  using cache = directional_cache<Spectrum>;
  using sample_result = typename cache::sample_result;

  // epoch: the snapshot's change counter, or nullptr (a view that is always current)
  explicit leaf_view(const leaf_header<Spectrum>& h, const std::uint64_t* epoch = nullptr)
      : h_(&h), epoch_(epoch), seen_(epoch ? *epoch : 0) {}

  // false once the cache has changed since the view was taken (docs/method.md, "The vertex
  // distribution"): its values may then be another state's.
  bool current() const { return !epoch_ || *epoch_ == seen_; }

  std::uint32_t node() const { return h_->node; }
  grid_shape shape() const { return h_->shape; }
  bool uniform() const { return h_->uniform; }
  // G = ∫ g̃/4π, the leaf's mean coefficient (§4.1).
  const Spectrum& mean() const { return h_->mean; }
  // The leaf's 16 spherical-harmonic coefficients P_lm, or nullptr if it keeps none.
  const Spectrum* harmonics() const { return h_->harmonics; }
  float residual_second_moment() const { return h_->residual_m2; }
  std::uint32_t residual_count() const { return h_->residual_count; }
  // How its vertices use it this stage (the vertex policy).
  const vertex_choice& choice() const { return h_->choice; }

  // g̃ at (s, t) or at a direction, of the given order (0 for cv_order::none).
  template <cv_order Order>
  Spectrum cached_radiance_at(const glm::vec2& st) const {
    return bspline_grid<Spectrum>::template evaluate_raw<Order>(h_->coefficients, h_->shape,
                                                                h_->polar0, h_->polar1, st);
  }
  template <cv_order Order>
  Spectrum cached_radiance(const glm::vec3& w) const {
    return cached_radiance_at<Order>(direction_to_st(w));
  }

  // The coefficient c_k of cell k (the mean of its records: g̃ of order 0 there), k < cells.
  const Spectrum& coefficient(std::uint32_t k) const {
    assert(k < h_->shape.cells());
    return h_->coefficients[k];
  }

  // q_k, the PDF tree's value of cell k (sample() ignores it while uniform()).
  scalar pdf_coefficient(std::uint32_t k) const { return h_->pdf->leaf(k); }

  // Density of sample() in cell k and at a direction.
  float cell_pdf(std::uint32_t k) const {
    return cache::cell_pdf_of(*h_->pdf, h_->shape, h_->uniform, k);
  }
  float pdf(const glm::vec3& w) const { return cell_pdf(cell_of_direction(w, h_->shape)); }

  // ω from the cache's PDF, u ∈ [0, 1)³: u.x the cell, (u.y, u.z) the point inside it.
  sample_result sample(const glm::vec3& u) const {
    return cache::sample_of(*h_->pdf, h_->shape, h_->uniform, u);
  }

 private:
  const leaf_header<Spectrum>* h_;
  const std::uint64_t* epoch_;
  std::uint64_t seen_;
};

// What a point query along a ray reads of node n, in one place.
template <typename Spectrum>
struct node_summary {
  Spectrum mean;                     // G
  float residual_m2 = 0.0f;          // the learned residual second moment (inner: the mean)
  std::uint32_t residual_count = 0;  // how many residuals it has seen (inner: the least)
};

template <typename Spectrum>
class cache_snapshot {
 public:
  using index = std::uint32_t;
  static constexpr index leaf_bit = index(1) << 31;

  // Bytes per node and per leaf slot of the arrays (with the harmonics' stores if kept).
  static constexpr std::size_t bytes_per_node(bool harmonics) {
    return sizeof(index) + sizeof(node_summary<Spectrum>) +
           (harmonics ? sizeof(std::array<Spectrum, 3>) : 0);
  }
  static constexpr std::size_t bytes_per_leaf(bool harmonics) {
    return sizeof(leaf_header<Spectrum>) + (harmonics ? sizeof(leaf_harmonics) : 0);
  }

  // Rebuilds every array from the octree (O(nodes)); capacities follow the octree's, so that
  // the cache's memory budget can predict them.
  // harmonics: also project every leaf onto spherical harmonics (O(cells) per leaf and per
  // rebuild or refresh).
  template <typename Tree>
  void rebuild(const Tree& tree, bool harmonics = false) {
    harmonics_ = harmonics;
    ++epoch_.value;
    bounds_ = tree.bounds();
    const auto& nodes = tree.nodes();
    const std::size_t node_cap = tree.node_capacity(), leaf_cap = tree.payload_capacity();
    fit(child_, node_cap, nodes.size());
    fit(node_, node_cap, nodes.size());
    fit(leaf_, leaf_cap, tree.leaf_count());
    if (harmonics_) {  // the stores follow the arrays' capacities too
      fit(store_, leaf_cap, tree.leaf_count());
      fit(dipole_, node_cap, nodes.size());
    } else {
      decltype(store_)().swap(store_);
      decltype(dipole_)().swap(dipole_);
      sh_ = sh_cell_integral_set();
    }
    for (index n = 0; n < index(nodes.size()); ++n) {
      if (nodes[n].first_child != 0) {
        child_[n] = nodes[n].first_child;
      } else {
        const index slot = nodes[n].payload;
        child_[n] = leaf_bit | slot;
        const auto& c = tree.payload(n);
        leaf_[slot].assign(c, n, integrals(c.shape()),
                           harmonics_ ? store_[slot].value.data() : nullptr,
                           harmonics_ && !projected(slot, c));
        node_[n] = summary(leaf_[slot]);
        if (harmonics_) set_dipole(n, leaf_[slot]);
      }
    }
    // inner means bottom-up: children always have larger indices than their parent
    for (index n = index(nodes.size()); n-- > 0;)
      if (nodes[n].first_child != 0) {
        node_[n] = inner_summary(nodes[n].first_child);
        if (harmonics_) set_inner_dipole(n, nodes[n].first_child);
      }
    build_grid(tree);
  }

  // After one record changed leaf n (immediate learning): its header and its ancestors' G.
  // `cell` is the cell the record changed, by `change` (the projection follows in O(16)).
  template <typename Tree>
  void refresh_leaf(const Tree& tree, index n, std::uint32_t cell, const Spectrum& change) {
    assert(!(child_[n] < leaf_bit));
    ++epoch_.value;
    leaf_header<Spectrum>& h = leaf_[child_[n] & ~leaf_bit];
    h.refresh(tree.payload(n), integrals(h.shape), cell, change);
    node_[n] = summary(h);
    if (harmonics_) set_dipole(n, h);
    for (index m = n; m != 0;) {
      m = tree.at(m).parent;
      node_[m] = inner_summary(child_[m]);
      if (harmonics_) set_inner_dipole(m, child_[m]);
    }
  }

  const aabb& bounds() const { return bounds_; }
  std::size_t node_count() const { return child_.size(); }
  bool is_leaf(index n) const { return !(child_[n] < leaf_bit); }

  // The leaf containing x (clamped into the bounds), or the node at `level` above it: from
  // the grid's node at depth D, then down the tree.
  index locate(const glm::vec3& x, std::uint32_t level = ~std::uint32_t(0)) const {
    const glm::vec3 p = bounds_.clamp(x);
    if (level < grid_depth_)
      return descend_to(bounds_, p, level, [this](index n) { return first_child(n); });
    const float cells = float(1u << grid_depth_);
    std::uint32_t i[3];
    for (int a = 0; a < 3; ++a) {
      const float v = (p[a] - bounds_.lower[a]) * grid_scale_[a];
      i[a] = v < cells ? std::uint32_t(v) : (1u << grid_depth_) - 1;  // p ≥ lower: v ≥ 0
    }
    index n = grid_[(((i[2] << grid_depth_) | i[1]) << grid_depth_) | i[0]];
    if (is_leaf(n)) return n;
    // an inner node at depth D: continue from its box
    aabb box;
    for (int a = 0; a < 3; ++a) {
      box.lower[a] = bounds_.lower[a] + float(i[a]) * grid_cell_[a];
      box.upper[a] = box.lower[a] + grid_cell_[a];
    }
    return descend_to(
        box, p, level - grid_depth_, [this](index m) { return first_child(m); }, n);
  }
  // G of node n (a leaf's or an inner node's).
  const Spectrum& mean(index n) const { return node_[n].mean; }
  const node_summary<Spectrum>& summary(index n) const { return node_[n]; }
  const leaf_header<Spectrum>& header(index leaf_node) const {
    assert(is_leaf(leaf_node));
    return leaf_[child_[leaf_node] & ~leaf_bit];
  }
  leaf_view<Spectrum> view(index leaf_node) const {
    return leaf_view<Spectrum>(header(leaf_node), &epoch_.value);
  }
  // True if the leaves keep harmonics (rebuild's flag).
  bool harmonics() const { return harmonics_; }
  // Bytes of the cell-integral tables, now and after one of shape g is added if needed.
  std::size_t integral_bytes() const { return sh_.bytes(); }
  std::size_t integral_bytes_with(grid_shape g) const {
    return sh_.bytes() + (harmonics_ ? sh_.bytes_to_add(g) : 0);
  }
  // Node n's degree-1 harmonics P_1m (a leaf's; an inner node's the mean of its children's),
  // so that a ray's knot reads ∫ L·Φ ≈ mean + a_1·Σ_m P_1m·Y_1m(axis) of a zonal lobe from
  // them and the mean alone; nullptr without harmonics.
  const Spectrum* dipole(index n) const { return harmonics_ ? dipole_[n].data() : nullptr; }
  // Counts every change of the arrays (rebuild, refresh_leaf).
  std::uint64_t epoch() const { return epoch_.value; }
  leaf_view<Spectrum> view_at(const glm::vec3& x) const { return view(locate(x)); }

  std::size_t bytes() const {
    return child_.capacity() * sizeof(index) + node_.capacity() * sizeof(node_summary<Spectrum>) +
           leaf_.capacity() * sizeof(leaf_header<Spectrum>) + grid_.capacity() * sizeof(index) +
           store_.capacity() * sizeof(leaf_harmonics) +
           dipole_.capacity() * sizeof(std::array<Spectrum, 3>) + sh_.bytes();
  }
  // The grid's size in bytes for an octree whose deepest leaf is at `depth`.
  static std::size_t grid_bytes_for(std::uint32_t depth) {
    const std::uint32_t d = depth < max_grid_depth ? depth : max_grid_depth;
    return (std::size_t(1) << (3 * d)) * sizeof(index);
  }
  static constexpr std::uint32_t max_grid_depth = 5;

 private:
  index first_child(index n) const { return child_[n] < leaf_bit ? child_[n] : index(0); }
  // v with at least `capacity` reserved and n elements.
  template <typename V>
  static void fit(V& v, std::size_t capacity, std::size_t n) {
    v.reserve(capacity);
    v.resize(n);
  }
  const sh_cell_integrals* integrals(grid_shape g) { return harmonics_ ? sh_.find(g) : nullptr; }
  // True if slot's store already holds the projection of leaf c as it is (the same cells, no
  // record since), which the rebuild then keeps; records the key otherwise. A stale
  // projection could only loosen the harmonic form, never bias it (docs/method.md).
  bool projected(index slot, const directional_cache<Spectrum>& c) {
    const projection_key key{c.control_variate().data(), c.counter_sum(), c.shape()};
    projection_key& old = store_[slot].key;
    const bool same =
        old.cells == key.cells && old.counter_sum == key.counter_sum && old.shape == key.shape;
    old = key;
    return same;
  }

  // Fills the grid from the tree top-down: a node at depth D, or a shallower leaf, covers
  // its box's cells.
  template <typename Tree>
  void build_grid(const Tree& tree) {
    const std::uint32_t D = tree.max_depth() < max_grid_depth ? tree.max_depth() : max_grid_depth;
    grid_depth_ = D;
    const std::uint32_t res = 1u << D;
    grid_.assign(std::size_t(1) << (3 * D), 0);
    for (int a = 0; a < 3; ++a) {
      grid_cell_[a] = (bounds_.upper[a] - bounds_.lower[a]) / float(res);
      grid_scale_[a] = float(res) / (bounds_.upper[a] - bounds_.lower[a]);
    }
    struct item {
      index node;
      std::uint32_t depth, x, y, z;  // the node's first cell, at grid resolution
    };
    item stack[8 * max_grid_depth + 8];
    int top = 0;
    stack[top++] = {0, 0, 0, 0, 0};
    while (top > 0) {
      const item it = stack[--top];
      const index child = first_child(it.node);
      if (child == 0 || it.depth == D) {
        const std::uint32_t size = res >> it.depth;
        for (std::uint32_t z = it.z; z < it.z + size; ++z)
          for (std::uint32_t y = it.y; y < it.y + size; ++y)
            for (std::uint32_t x = it.x; x < it.x + size; ++x)
              grid_[(((z << D) | y) << D) | x] = it.node;
        continue;
      }
      const std::uint32_t half = res >> (it.depth + 1);
      for (std::uint32_t o = 0; o < 8; ++o)
        stack[top++] = {child + o, it.depth + 1, it.x + ((o & 1u) ? half : 0),
                        it.y + ((o & 2u) ? half : 0), it.z + ((o & 4u) ? half : 0)};
    }
  }

  static node_summary<Spectrum> summary(const leaf_header<Spectrum>& h) {
    return {h.mean, h.residual_m2, h.residual_count};
  }
  // The node dipoles (harmonics only): a leaf's P_1m, an inner node's the mean of its children's.
  void set_dipole(index n, const leaf_header<Spectrum>& h) {
    for (int m = 0; m < 3; ++m)
      dipole_[n][std::size_t(m)] =
          h.harmonics ? h.harmonics[1 + m] : spectrum_traits<Spectrum>::zero();
  }
  void set_inner_dipole(index n, index first) {
    for (int m = 0; m < 3; ++m) {
      Spectrum sum = dipole_[first][std::size_t(m)];
      for (index c = 1; c < 8; ++c) sum = sum + dipole_[first + c][std::size_t(m)];
      dipole_[n][std::size_t(m)] = scale(sum, 0.125f);
    }
  }
  // An inner node: the mean of its children's G and residual moments, the least count.
  node_summary<Spectrum> inner_summary(index first) const {
    node_summary<Spectrum> s = node_[first];
    for (index c = 1; c < 8; ++c) {
      const auto& o = node_[first + c];
      s.mean = s.mean + o.mean;
      s.residual_m2 += o.residual_m2;
      s.residual_count = o.residual_count < s.residual_count ? o.residual_count : s.residual_count;
    }
    s.mean = scale(s.mean, 0.125f);
    s.residual_m2 *= 0.125f;
    return s;
  }

  aabb bounds_{};
  std::vector<index> child_;
  std::vector<node_summary<Spectrum>> node_;
  std::vector<leaf_header<Spectrum>> leaf_;
  std::vector<index> grid_;
  std::uint32_t grid_depth_ = 0;
  glm::vec3 grid_cell_{1.0f}, grid_scale_{1.0f};
  change_counter epoch_;
  bool harmonics_ = false;
  sh_cell_integral_set sh_;                      // cell integrals of the shapes met
  std::vector<std::array<Spectrum, 3>> dipole_;  // per node: P_1m (harmonics)
  struct projection_key {                        // what a slot's projection was made from
    const Spectrum* cells = nullptr;
    std::uint64_t counter_sum = 0;
    grid_shape shape{0, 0};
  };
  struct leaf_harmonics {  // per leaf slot (harmonics): P_lm and what they were made from
    std::array<Spectrum, sh_terms> value;
    projection_key key;
  };
  std::vector<leaf_harmonics> store_;
};

}  // namespace smc
