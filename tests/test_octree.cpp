#include "smc/octree.hpp"
#include "smc/random.hpp"

#include <catch2/catch.hpp>

#include <glm/geometric.hpp>

#include <cmath>
#include <limits>
#include <vector>

using namespace smc;

namespace {
struct tag {
  int generation = 0;
  std::uint32_t octant = 0;
};
using tree_t = octree<tag>;

tag child_of(const tag& parent, std::uint32_t o) { return {parent.generation + 1, o}; }

glm::vec3 random_point(pcg32& rng, const aabb& b) {
  return b.lower + glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * b.extent();
}
}  // namespace

TEST_CASE("locate finds the leaf whose box contains the point", "[octree]") {
  const aabb bounds{{-1, -2, 0}, {3, 2, 1}};
  tree_t tree(bounds, tag{});
  pcg32 rng(1, 1);
  // split random leaves, deeper where points fall
  for (int s = 0; s < 300; ++s) {
    const auto loc = tree.locate(random_point(rng, {{-1, -2, 0}, {0, 0, 0.5f}}));
    REQUIRE_FALSE(loc.clamped);
    if (tree.depth(loc.leaf) < 7) tree.split(loc.leaf, child_of);
  }
  CHECK(tree.leaf_count() == 7 * ((tree.node_count() - 1) / 8) + 1);
  CHECK(tree.node_count() % 8 == 1);
  for (int n = 0; n < 100000; ++n) {
    const glm::vec3 p = random_point(rng, bounds);
    const auto loc = tree.locate(p);
    REQUIRE(tree.is_leaf(loc.leaf));
    const aabb box = tree.box_of(loc.leaf);
    REQUIRE(box.contains(p));
    REQUIRE(tree.payload(loc.leaf).generation == int(tree.depth(loc.leaf)));
  }
  CHECK(tree.outside_points() == 0);
  CHECK(tree.max_depth() == 7);
}

TEST_CASE("points on faces, outside the bounds and NaN", "[octree]") {
  const aabb bounds{{0, 0, 0}, {1, 1, 1}};
  tree_t tree(bounds, tag{});
  tree.split(0, child_of);
  // a point on a splitting plane belongs to the upper half
  CHECK(tree.payload(tree.locate({0.5f, 0.5f, 0.5f}).leaf).octant == 7);
  CHECK(tree.payload(tree.locate({0.5f, 0.25f, 0.25f}).leaf).octant == 1);
  // the root's faces and corners are inside
  auto loc = tree.locate({1.0f, 1.0f, 1.0f});
  CHECK_FALSE(loc.clamped);
  CHECK(tree.payload(loc.leaf).octant == 7);
  loc = tree.locate({0.0f, 0.0f, 0.0f});
  CHECK_FALSE(loc.clamped);
  CHECK(tree.payload(loc.leaf).octant == 0);
  // outside: clamped to the nearest leaf, and counted
  loc = tree.locate({5.0f, -3.0f, 0.75f});
  CHECK(loc.clamped);
  CHECK(tree.payload(loc.leaf).octant == (1u | 4u));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  loc = tree.locate({nan, 0.9f, 0.9f});
  CHECK(loc.clamped);
  CHECK(tree.payload(loc.leaf).octant == (2u | 4u));  // NaN → the lower side
  loc = tree.locate({inf, -inf, nan});
  CHECK(loc.clamped);
  CHECK(tree.is_leaf(loc.leaf));
  CHECK(tree.outside_points() == 3);
}

TEST_CASE("split makes 8 children from the caller's function", "[octree]") {
  tree_t tree({{0, 0, 0}, {1, 1, 1}}, tag{});
  const auto first = tree.split(0, child_of);
  CHECK(first == 1);
  CHECK_FALSE(tree.is_leaf(0));
  CHECK(tree.leaf_count() == 8);
  CHECK(tree.node_count() == 9);
  for (std::uint32_t o = 0; o < 8; ++o) {
    CHECK(tree.is_leaf(first + o));
    CHECK(tree.payload(first + o).octant == o);
    CHECK(tree.depth(first + o) == 1);
    const aabb b = tree.box_of(first + o);
    CHECK(b.lower == glm::vec3(o & 1u ? 0.5f : 0.0f, o & 2u ? 0.5f : 0.0f, o & 4u ? 0.5f : 0.0f));
  }
  int leaves = 0;
  tree.for_each_leaf([&](tree_t::index, const tag&) { ++leaves; });
  CHECK(leaves == 8);
}

TEST_CASE("invalid bounds are refused with a message", "[octree]") {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(tree_t(aabb{{0, 0, 0}, {0, 1, 1}}, tag{}), Catch::Contains("lower < upper"));
  CHECK_THROWS_AS(tree_t(aabb{{1, 0, 0}, {0, 1, 1}}, tag{}), std::invalid_argument);
  CHECK_THROWS_AS(tree_t(aabb{{nan, 0, 0}, {1, 1, 1}}, tag{}), std::invalid_argument);
}

TEST_CASE("ray traversal visits the crossed leaves in order", "[octree]") {
  const aabb bounds{{-1, -1, -1}, {1, 1, 1}};
  tree_t tree(bounds, tag{});
  pcg32 rng(5, 5);
  for (int s = 0; s < 200; ++s) {
    const auto loc = tree.locate(random_point(rng, {{-1, -1, -1}, {0.3f, 0.2f, 0.5f}}));
    if (tree.depth(loc.leaf) < 6) tree.split(loc.leaf, child_of);
  }
  for (int n = 0; n < 5000; ++n) {
    glm::vec3 o = random_point(rng, {{-3, -3, -3}, {3, 3, 3}});
    glm::vec3 d = glm::normalize(random_point(rng, bounds));
    if (n % 10 == 0) d = glm::vec3(0, 0, n % 20 == 0 ? 1.0f : -1.0f);  // axis-aligned rays
    if (n % 10 == 0) o = glm::vec3(0.0f, 0.0f, -4.0f * d.z);           // along a splitting plane
    float prev = -1.0f, covered = 0.0f, first = -1.0f;
    bool ordered = true, contains = true;
    tree.for_each_leaf_along(o, d, 0.0f, 100.0f, [&](float t_in, float t_out, tree_t::index leaf) {
      if (first < 0.0f) first = t_in;
      ordered &= prev < 0.0f || std::abs(t_in - prev) <= 1e-4f;
      ordered &= t_out > t_in;
      prev = t_out;
      covered += t_out - t_in;
      // the midpoint of the interval lies in the leaf's box
      const glm::vec3 mid = o + 0.5f * (t_in + t_out) * d;
      const aabb b = tree.box_of(leaf);
      contains &= mid.x >= b.lower.x - 1e-4f && mid.x <= b.upper.x + 1e-4f &&
                  mid.y >= b.lower.y - 1e-4f && mid.y <= b.upper.y + 1e-4f &&
                  mid.z >= b.lower.z - 1e-4f && mid.z <= b.upper.z + 1e-4f;
    });
    REQUIRE(ordered);
    REQUIRE(contains);
    // the intervals cover the chord through the box
    float lo = 0.0f, hi = 100.0f;
    bool hit = true;
    for (int a = 0; a < 3; ++a) {
      if (d[a] == 0.0f) {
        hit &= o[a] >= -1.0f && o[a] <= 1.0f;
        continue;
      }
      float ta = (-1.0f - o[a]) / d[a], tb = (1.0f - o[a]) / d[a];
      if (ta > tb) std::swap(ta, tb);
      lo = std::max(lo, ta);
      hi = std::min(hi, tb);
    }
    const float chord = hit && hi > lo ? hi - lo : 0.0f;
    REQUIRE(std::abs(covered - chord) <= 1e-4f);
  }
}
