// A spatial octree over an axis-aligned box, generic over its leaves' payload (§4.3).
//
// Nodes live in one flat array with 32-bit indices; the 8 children of a node are consecutive,
// so a node stores only its first child (0 = leaf: the root, node 0, is nobody's child).
// Child octant bits: 1 = +x half, 2 = +y half, 4 = +z half. Leaves own one payload each, in a
// second flat array; the octree knows nothing of what a payload is.
//
// Points: locate(x) descends in O(depth). A point on a splitting plane belongs to the upper
// half (x ≥ centre). A point outside the bounds, or with a NaN coordinate, is clamped to the
// nearest point of the box (NaN → the box's minimum corner) and then located; such points
// are counted (outside_points(), relaxed atomic: locate() stays const and thread-safe).
#pragma once

#include <glm/common.hpp>
#include <glm/vec3.hpp>

#include <atomic>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <utility>
#include <vector>

namespace smc {

struct aabb {
  glm::vec3 lower{0.0f};
  glm::vec3 upper{0.0f};

  glm::vec3 extent() const { return upper - lower; }
  glm::vec3 centre() const { return 0.5f * (lower + upper); }
  // Finite, with lower < upper on every axis.
  bool valid() const {
    for (int a = 0; a < 3; ++a)
      if (!(std::isfinite(lower[a]) && std::isfinite(upper[a]) && lower[a] < upper[a]))
        return false;
    return true;
  }
  bool contains(const glm::vec3& p) const {
    return p.x >= lower.x && p.x <= upper.x && p.y >= lower.y && p.y <= upper.y && p.z >= lower.z &&
           p.z <= upper.z;
  }
  // The nearest point of the box (NaN coordinates → the lower corner's). Branch-free.
  glm::vec3 clamp(const glm::vec3& p) const {
    glm::vec3 q;
    for (int a = 0; a < 3; ++a) {
      const float v = p[a] > lower[a] ? p[a] : lower[a];  // NaN → lower
      q[a] = v < upper[a] ? v : upper[a];
    }
    return q;
  }
  // The octant-th eighth of the box.
  aabb octant(std::uint32_t o) const {
    const glm::vec3 c = centre();
    aabb b;
    for (int a = 0; a < 3; ++a) {
      const bool hi = (o >> a) & 1u;
      b.lower[a] = hi ? c[a] : lower[a];
      b.upper[a] = hi ? upper[a] : c[a];
    }
    return b;
  }
};

// The point descent shared by the octree and its query snapshot: from node `start`, whose box
// is `box`, to the node containing p (inside the box) `levels` further down or a shallower
// leaf. first_child(n) is the index of n's first child, 0 for a leaf (the root is nobody's
// child).
template <typename FirstChild>
std::uint32_t descend_to(const aabb& box, const glm::vec3& p, std::uint32_t levels,
                         FirstChild&& first_child, std::uint32_t start = 0) {
  glm::vec3 c = box.centre(), half = 0.5f * box.extent();
  std::uint32_t n = start;
  for (std::uint32_t d = 0; d < levels; ++d) {
    const std::uint32_t child = first_child(n);
    if (child == 0) break;
    half *= 0.5f;
    const std::uint32_t o = std::uint32_t(p.x >= c.x) | (std::uint32_t(p.y >= c.y) << 1) |
                            (std::uint32_t(p.z >= c.z) << 2);
    c += glm::vec3(o & 1u ? half.x : -half.x, o & 2u ? half.y : -half.y, o & 4u ? half.z : -half.z);
    n = child + o;
  }
  return n;
}

template <typename Payload>
class octree {
 public:
  using index = std::uint32_t;
  static constexpr index root = 0;

  struct node {
    index first_child = 0;  // 0: a leaf
    index payload = 0;      // leaves: index into the payload array
    index parent = 0;       // the root's parent is itself
    std::uint32_t depth = 0;
  };

  struct location {
    index leaf;
    bool clamped;  // the point was outside the bounds (or NaN) and was clamped
  };

  octree(const aabb& bounds, Payload root_payload) : bounds_(bounds) {
    if (!bounds.valid())
      throw std::invalid_argument(
          "smc::octree: bounds must be finite with lower < upper on every axis");
    nodes_.push_back(node{});
    payloads_.push_back(std::move(root_payload));
  }
  // An octree from stored arrays (serialize.hpp), validated: node 0 is the root; every
  // internal node's 8 children are in range, consecutive, name it as parent and lie one level
  // deeper; every node is reached from the root exactly once (no cycles, no orphans); leaves
  // use each payload exactly once. Throws std::invalid_argument naming the first violation.
  static octree from_parts(const aabb& bounds, std::vector<node> nodes,
                           std::vector<Payload> payloads) {
    if (!bounds.valid()) throw std::invalid_argument("smc::octree: invalid bounds");
    if (nodes.empty() || nodes.size() > 0xffffffffu || (nodes.size() - 1) % 8 != 0)
      throw std::invalid_argument("smc::octree: node count must be 8k + 1");
    const std::size_t n = nodes.size();
    std::vector<unsigned char> seen(n, 0), used(payloads.size(), 0);
    std::vector<index> queue{root};
    seen[root] = 1;
    if (nodes[root].depth != 0 || nodes[root].parent != root)
      throw std::invalid_argument("smc::octree: bad root");
    std::size_t leaves = 0;
    std::uint32_t deepest = 0;
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const index m = queue[head];
      const node& nd = nodes[m];
      deepest = nd.depth > deepest ? nd.depth : deepest;
      if (nd.first_child == 0) {
        if (nd.payload >= payloads.size() || used[nd.payload]++)
          throw std::invalid_argument(
              "smc::octree: a leaf's payload index is out of range or shared");
        ++leaves;
        continue;
      }
      if (nd.first_child >= n || n - nd.first_child < 8 || (nd.first_child - 1) % 8 != 0)
        throw std::invalid_argument("smc::octree: child index out of range");
      if (nd.depth >= 64) throw std::invalid_argument("smc::octree: tree too deep");
      for (index c = nd.first_child; c < nd.first_child + 8; ++c) {
        if (seen[c]++)
          throw std::invalid_argument(
              "smc::octree: a node is reached twice (cycle or shared child)");
        if (nodes[c].parent != m || nodes[c].depth != nd.depth + 1)
          throw std::invalid_argument("smc::octree: a child's parent or depth is inconsistent");
        queue.push_back(c);
      }
    }
    if (queue.size() != n) throw std::invalid_argument("smc::octree: unreachable nodes");
    if (leaves != payloads.size()) throw std::invalid_argument("smc::octree: unused payloads");
    octree t(bounds);
    t.nodes_ = std::move(nodes);
    t.payloads_ = std::move(payloads);
    t.max_depth_ = deepest;
    return t;
  }

  const std::vector<node>& nodes() const { return nodes_; }
  const std::vector<Payload>& payloads() const { return payloads_; }

  // Copies copy the arrays; moves take them (O(1), no allocation). The atomic counter is
  // copied by value.
  octree(const octree& o)
      : bounds_(o.bounds_),
        nodes_(o.nodes_),
        payloads_(o.payloads_),
        max_depth_(o.max_depth_),
        outside_(o.outside_.load(std::memory_order_relaxed)) {}
  octree(octree&& o) noexcept
      : bounds_(o.bounds_),
        nodes_(std::move(o.nodes_)),
        payloads_(std::move(o.payloads_)),
        max_depth_(o.max_depth_),
        outside_(o.outside_.load(std::memory_order_relaxed)) {}
  octree& operator=(const octree& o) {
    if (this != &o) {
      octree copy(o);
      *this = std::move(copy);
    }
    return *this;
  }
  octree& operator=(octree&& o) noexcept {
    if (this != &o) {
      bounds_ = o.bounds_;
      nodes_ = std::move(o.nodes_);
      payloads_ = std::move(o.payloads_);
      max_depth_ = o.max_depth_;
      outside_.store(o.outside_.load(std::memory_order_relaxed), std::memory_order_relaxed);
    }
    return *this;
  }
  ~octree() = default;

  const aabb& bounds() const { return bounds_; }
  bool is_leaf(index n) const { return nodes_[n].first_child == 0; }
  const node& at(index n) const { return nodes_[n]; }
  std::uint32_t depth(index n) const { return nodes_[n].depth; }
  std::uint32_t max_depth() const { return max_depth_; }
  std::size_t node_count() const { return nodes_.size(); }
  std::size_t leaf_count() const { return payloads_.size(); }
  std::uint64_t outside_points() const { return outside_.load(std::memory_order_relaxed); }
  // Counts x if it is outside the bounds (or NaN), as locate() does; true if it was.
  bool count_if_outside(const glm::vec3& x) const {
    const bool outside = !bounds_.contains(x);
    if (outside) outside_.fetch_add(1, std::memory_order_relaxed);
    return outside;
  }

  Payload& payload(index leaf) {
    assert(is_leaf(leaf));
    return payloads_[nodes_[leaf].payload];
  }
  const Payload& payload(index leaf) const {
    assert(is_leaf(leaf));
    return payloads_[nodes_[leaf].payload];
  }

  // The leaf containing x, in O(depth).
  location locate(const glm::vec3& x) const {
    const bool outside = count_if_outside(x);
    return {descend(outside ? bounds_.clamp(x) : x, ~std::uint32_t(0)), outside};
  }

  // Visits the leaves a ray segment o + t·d, t ∈ [t0, t1], crosses, in order along the ray:
  // f(t_in, t_out, leaf), with consecutive intervals sharing their ends. The segment is first
  // clipped to the bounds (nothing is visited if it misses them). Top-down: each internal
  // node splits its interval at the ray's crossings of its three mid-planes, and each piece
  // goes to the child containing the piece's midpoint, so the cost is O(nodes crossed) and a
  // ray grazing a plane or an edge never stalls.
  template <typename F>
  void for_each_leaf_along(const glm::vec3& o, const glm::vec3& d, float t0, float t1,
                           F&& f) const {
    for_each_node_along(o, d, t0, t1, ~std::uint32_t(0), std::forward<F>(f));
  }

  // As for_each_leaf_along, but stops descending at `max_level`: f receives leaves shallower
  // than that and internal nodes at that level (a coarser partition of the ray).
  template <typename F>
  void for_each_node_along(const glm::vec3& o, const glm::vec3& d, float t0, float t1,
                           std::uint32_t max_level, F&& f) const {
    float lo = t0, hi = t1;
    for (int a = 0; a < 3; ++a) {  // slab clip to the root box
      if (d[a] == 0.0f) {
        if (o[a] < bounds_.lower[a] || o[a] > bounds_.upper[a]) return;
        continue;
      }
      float ta = (bounds_.lower[a] - o[a]) / d[a], tb = (bounds_.upper[a] - o[a]) / d[a];
      if (ta > tb) std::swap(ta, tb);
      lo = ta > lo ? ta : lo;
      hi = tb < hi ? tb : hi;
    }
    if (!(lo < hi)) return;
    const glm::vec3 inv_d(d.x != 0.0f ? 1.0f / d.x : 0.0f, d.y != 0.0f ? 1.0f / d.y : 0.0f,
                          d.z != 0.0f ? 1.0f / d.z : 0.0f);
    struct item {
      index node;
      glm::vec3 centre, half;
      float ta, tb;
    };
    item stack[4 * 64];  // ≤ 3 pending siblings per level
    int top = 0;
    stack[top++] = {root, bounds_.centre(), 0.5f * bounds_.extent(), lo, hi};
    while (top > 0) {
      const item it = stack[--top];
      const node& nd = nodes_[it.node];
      if (nd.first_child == 0 || nd.depth >= max_level) {
        f(it.ta, it.tb, it.node);
        continue;
      }
      // the interval's pieces between the crossings of the three mid-planes, in order
      float cuts[5];
      int n = 0;
      cuts[n++] = it.ta;
      for (int a = 0; a < 3; ++a) {
        if (d[a] == 0.0f) continue;
        const float tm = (it.centre[a] - o[a]) * inv_d[a];
        if (tm > it.ta && tm < it.tb) cuts[n++] = tm;
      }
      for (int a = 2; a < n; ++a)  // insertion sort of ≤ 3 crossings
        for (int b = a; b > 1 && cuts[b] < cuts[b - 1]; --b) std::swap(cuts[b], cuts[b - 1]);
      cuts[n++] = it.tb;
      const glm::vec3 child_half = 0.5f * it.half;
      for (int k = n - 2; k >= 0; --k) {  // pushed last to first: popped in ray order
        if (!(cuts[k + 1] > cuts[k])) continue;
        const glm::vec3 m = o + (0.5f * (cuts[k] + cuts[k + 1])) * d;
        std::uint32_t oct = 0;
        glm::vec3 c = it.centre;
        for (int a = 0; a < 3; ++a) {
          const bool upper = m[a] >= it.centre[a];
          oct |= std::uint32_t(upper) << a;
          c[a] += upper ? child_half[a] : -child_half[a];
        }
        if (top < int(sizeof(stack) / sizeof(stack[0])))
          stack[top++] = {nd.first_child + oct, c, child_half, cuts[k], cuts[k + 1]};
      }
    }
  }

  // The leaf reached from node n by always taking its child of octant 0: a fixed
  // representative of n's subtree, O(depth).
  index first_leaf_below(index n) const {
    while (nodes_[n].first_child != 0) n = nodes_[n].first_child;
    return n;
  }
  // The node containing x at `level` (or the leaf, if shallower), O(level). Not counted.
  index locate_at_level(const glm::vec3& x, std::uint32_t level) const {
    return descend(bounds_.clamp(x), level);
  }

  // The box of node n, in O(depth).
  aabb box_of(index n) const {
    std::uint32_t octants[64];
    std::uint32_t count = 0;
    for (index m = n; m != root && count < 64; m = nodes_[m].parent)
      octants[count++] = m - nodes_[nodes_[m].parent].first_child;
    aabb b = bounds_;
    while (count > 0) b = b.octant(octants[--count]);
    return b;
  }

  // Splits a leaf into 8 children whose payloads are make_child(parent_payload, octant).
  // The parent's payload is destroyed afterwards. Returns the first child's index.
  template <typename MakeChild>
  index split(index leaf, MakeChild&& make_child) {
    assert(is_leaf(leaf));
    const index first = index(nodes_.size());
    const index slot = nodes_[leaf].payload;
    const std::uint32_t d = nodes_[leaf].depth + 1;
    // children first (make_child reads the parent payload), then the parent's slot is reused
    std::vector<Payload> children;
    children.reserve(8);
    for (std::uint32_t o = 0; o < 8; ++o) children.push_back(make_child(payloads_[slot], o));
    payloads_[slot] = std::move(children[0]);
    nodes_.push_back(node{0, slot, leaf, d});
    for (std::uint32_t o = 1; o < 8; ++o) {
      nodes_.push_back(node{0, index(payloads_.size()), leaf, d});
      payloads_.push_back(std::move(children[o]));
    }
    nodes_[leaf].first_child = first;
    max_depth_ = d > max_depth_ ? d : max_depth_;
    return first;
  }

  // Capacity reservations, so a caller can bound the growth of the two arrays.
  void reserve(std::size_t nodes, std::size_t leaves) {
    nodes_.reserve(nodes);
    payloads_.reserve(leaves);
  }
  std::size_t node_capacity() const { return nodes_.capacity(); }
  std::size_t payload_capacity() const { return payloads_.capacity(); }
  // Bytes of the two flat arrays themselves (not what the payloads own).
  std::size_t bytes() const {
    return nodes_.capacity() * sizeof(node) + payloads_.capacity() * sizeof(Payload);
  }

  // Visits every leaf: f(leaf index, payload).
  template <typename F>
  void for_each_leaf(F&& f) const {
    for (index n = 0; n < index(nodes_.size()); ++n)
      if (is_leaf(n)) f(n, payloads_[nodes_[n].payload]);
  }

 private:
  explicit octree(const aabb& bounds) : bounds_(bounds) {}

  // From the root towards the point p (inside the bounds) down to `level` or a leaf.
  index descend(const glm::vec3& p, std::uint32_t level) const {
    return descend_to(bounds_, p, level, [this](index n) { return nodes_[n].first_child; });
  }

  aabb bounds_;
  std::vector<node> nodes_;
  std::vector<Payload> payloads_;
  std::uint32_t max_depth_ = 0;
  mutable std::atomic<std::uint64_t> outside_{0};
};

}  // namespace smc
