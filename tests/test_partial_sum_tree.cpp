#include "smc/partial_sum_tree.hpp"
#include "smc/random.hpp"

#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

using namespace smc;

using tree_f1 = partial_sum_tree<float, 2, 1>;  // the paper's binary tree
using tree_f4 = partial_sum_tree<float>;        // the default (fanout 8, buckets of 4)
using tree_f8 = partial_sum_tree<float, 16, 8>;
using tree_d4 = partial_sum_tree<double, 4, 4>;
using tree_f3 = partial_sum_tree<float, 3, 2>;  // odd fanout: padding on every level

namespace {
template <typename Tree>
Tree fresh_copy(const Tree& t) {
  std::vector<typename Tree::value_type> v(t.size());
  for (std::uint32_t i = 0; i < t.size(); ++i) v[i] = t.leaf(i);
  Tree u(t.size());
  u.assign(v);
  return u;
}
}  // namespace

TEMPLATE_TEST_CASE("partial sums are exact after random updates", "[partial_sum_tree]", tree_f1,
                   tree_f4, tree_f8, tree_d4, tree_f3) {
  using T = typename TestType::value_type;
  pcg32 rng(1, 1);
  for (std::uint32_t n : {1u, 2u, 3u, 5u, 17u, 100u, 512u, 1000u, 4096u}) {
    TestType tree(n);
    CHECK(tree.size() == n);
    CHECK(tree.total() == T(0));
    for (int step = 0; step < 20000; ++step) {
      const std::uint32_t i = rng.next_uint() % n;
      if (step % 3 == 0)
        tree.add(i, T(rng.next_float()));
      else
        tree.set(i, T(rng.next_float() * 10.0f));
    }
    // no drift: the maintained root equals a from-scratch rebuild bit for bit
    const TestType rebuilt = fresh_copy(tree);
    CHECK(tree.total() == rebuilt.total());
    double exact = 0.0;
    for (std::uint32_t i = 0; i < n; ++i) exact += double(tree.leaf(i));
    CHECK(std::abs(double(tree.total()) - exact) <= 1e-6 * exact);
  }
}

TEMPLATE_TEST_CASE("deferred writes then flush() make the tree set() makes, bit for bit",
                   "[partial_sum_tree]", tree_f1, tree_f4, tree_f8, tree_d4, tree_f3) {
  using T = typename TestType::value_type;
  pcg32 rng(9, 9);
  // up to 2048 leaves: every tree type gets spans wider than 8·K buckets (the bitmap walk)
  for (std::uint32_t n : {1u, 2u, 7u, 33u, 128u, 1000u, 2048u}) {
    TestType direct(n), deferred(n);
    for (int batch = 0; batch < 300; ++batch) {
      // up to 12 writes, or a batch as large as the tree (every group above rebuilt once)
      const std::uint32_t writes = batch % 10 == 9 ? n : 1 + rng.next_uint() % 12;
      for (std::uint32_t w = 0; w < writes; ++w) {
        const std::uint32_t i = rng.next_uint() % n;
        // values over many decades, zeros included: the rounding of every prefix is exercised
        const float e = rng.next_float();
        const T v = e < 0.1f ? T(0) : T(std::ldexp(rng.next_float(), -int(rng.next_uint() % 40)));
        direct.set(i, v);
        deferred.set_deferred(i, v);
      }
      CHECK(deferred.pending());
      deferred.flush();
      CHECK_FALSE(deferred.pending());
      bool same = direct.total() == deferred.total();
      for (std::uint32_t i = 0; i < n; ++i)
        same = same && direct.probability(i) == deferred.probability(i);
      for (int k = 0; k < 8; ++k) {
        const T u = T(rng.next_float());
        same = same && direct.sample(u).leaf == deferred.sample(u).leaf;
      }
      REQUIRE(same);
    }
  }
}

TEMPLATE_TEST_CASE("sampling frequencies follow the leaf values (chi2)", "[partial_sum_tree]",
                   tree_f1, tree_f4, tree_f8, tree_d4, tree_f3) {
  using T = typename TestType::value_type;
  pcg32 rng(2, 3);
  for (std::uint32_t n : {2u, 7u, 64u, 333u}) {
    TestType tree(n);
    std::vector<double> value(n);
    for (std::uint32_t i = 0; i < n; ++i) {
      // a spread of magnitudes, some exact zeros
      value[i] = (i % 5 == 3) ? 0.0 : std::pow(double(rng.next_float()) + 0.01, 3.0);
      tree.set(i, T(value[i]));
    }
    double tot = 0.0;
    for (double v : value) tot += v;
    const int samples = 200000;
    std::vector<double> observed(n, 0.0), expected(n);
    for (int s = 0; s < samples; ++s) {
      const auto r = tree.sample(T(rng.next_float()));
      REQUIRE(r.leaf < n);
      REQUIRE(r.probability == tree.probability(r.leaf));  // the sample reports its own pdf
      observed[r.leaf] += 1.0;
    }
    double sum_p = 0.0;
    for (std::uint32_t i = 0; i < n; ++i) {
      expected[i] = samples * double(tree.probability(i));
      sum_p += double(tree.probability(i));
      CHECK(std::abs(double(tree.probability(i)) - value[i] / tot) <= 1e-5);
      CHECK((value[i] > 0.0) == (tree.probability(i) > T(0)));
    }
    CHECK(std::abs(sum_p - 1.0) <= 1e-5);
    const auto res = smc_test::chi2_test(observed, expected);
    INFO("n = " << n << ", chi2 = " << res.statistic << ", dof = " << res.dof);
    CHECK(res.impossible == 0);
    CHECK(res.p_value >= smc_test::test_alpha);
  }
}

TEMPLATE_TEST_CASE("a leaf far below the prefix before it keeps a non-empty interval",
                   "[partial_sum_tree]", tree_f1, tree_f4, tree_f8, tree_f3) {
  // With round-to-nearest prefixes, 1e-9 after 1 added nothing (1 + 1e-9 == 1 in float): the
  // leaf was never drawn while its density said otherwise. Rounded up, its interval is at
  // least one ulp of the prefix, so some u draw it, as often as probability() says.
  TestType tree(4);
  const float v[4] = {1.0f, 1e-9f, 1.0f, 2.0f};
  for (std::uint32_t i = 0; i < 4; ++i) tree.set(i, v[i]);
  const double p = double(tree.probability(1));
  REQUIRE(p > 0.0);
  // every float u in [0.2 - 0.02, 0.2 + 0.02] (x = u·total crosses 1 near u = 0.25·…)
  const float lo = float(double(tree.probability(0)) - 0.02),
              hi = float(double(tree.probability(0)) + 0.02);
  double measure = 0.0;  // the u-measure of the draws of leaf 1
  for (float u = lo; u < hi; u = std::nextafter(u, 1.0f))
    if (tree.sample(u).leaf == 1) measure += double(std::nextafter(u, 1.0f) - u);
  INFO("probability " << p << ", measure of u drawing it " << measure);
  CHECK(measure > 0.0);
  CHECK(measure <= 4.0 * p);  // a few u-steps: the interval is about one float step wide
}

TEST_CASE("samples follow probability() at 2^15 leaves with q spread over 12 decades (chi2)",
          "[partial_sum_tree]") {
  // Log-uniform values from 1e-12 to 1: many leaves are tiny next to the prefix before them.
  // The test pools the bins whose expected count is below 5 (their union still has to match),
  // and fails on any draw of a leaf whose probability is 0.
  const std::uint32_t n = 1u << 15;
  tree_f4 tree(n);
  pcg32 rng(21, 5);
  for (std::uint32_t i = 0; i < n; ++i)
    tree.set(i, float(std::pow(10.0, -12.0 * rng.next_double())));
  const int samples = 4000000;
  std::vector<double> observed(n, 0.0), expected(n);
  for (int s = 0; s < samples; ++s) {
    const auto r = tree.sample(rng.next_float());
    observed[r.leaf] += 1.0;
  }
  double sum_p = 0.0;
  for (std::uint32_t i = 0; i < n; ++i) {
    expected[i] = samples * double(tree.probability(i));
    sum_p += double(tree.probability(i));
    REQUIRE(tree.probability(i) > 0.0f);
  }
  CHECK(std::abs(sum_p - 1.0) <= 1e-4);
  const auto res = smc_test::chi2_test(observed, expected);
  INFO("chi2 = " << res.statistic << ", dof = " << res.dof << ", pooled " << res.pooled_bins);
  CHECK(res.impossible == 0);
  CHECK(res.p_value >= smc_test::test_alpha);
}

TEMPLATE_TEST_CASE("zero leaves are never drawn, even at the edges of u", "[partial_sum_tree]",
                   tree_f1, tree_f4, tree_f3) {
  using T = typename TestType::value_type;
  TestType tree(9);
  tree.set(0, T(0));
  tree.set(4, T(1));
  tree.set(8, T(1e-30));
  for (T u : {T(0), T(0.5), T(0.9999999), std::nextafter(T(1), T(0))}) {
    const auto r = tree.sample(u);
    CHECK((r.leaf == 4 || r.leaf == 8));
  }
  // x landing exactly on a boundary followed by zero leaves
  TestType edge(8);
  edge.set(1, T(1));
  for (int k = 0; k < 1000; ++k) {
    const auto r = edge.sample(T(k) / T(1000));
    CHECK(r.leaf == 1);
  }
}

TEST_CASE("total 0 falls back to the uniform distribution", "[partial_sum_tree]") {
  tree_f4 tree(6);
  CHECK(tree.total() == 0.0f);
  CHECK(tree.probability(3) == Approx(1.0f / 6.0f));
  std::vector<double> observed(6, 0.0);
  pcg32 rng(4, 4);
  for (int s = 0; s < 60000; ++s) observed[tree.sample(rng.next_float()).leaf] += 1.0;
  const auto res = smc_test::chi2_test(observed, std::vector<double>(6, 10000.0));
  CHECK(res.p_value >= smc_test::test_alpha);
  // setting and clearing a leaf returns there
  tree.set(2, 5.0f);
  CHECK(tree.sample(0.7f).leaf == 2);
  tree.set(2, 0.0f);
  CHECK(tree.total() == 0.0f);
}

TEST_CASE("memory: about 1.6 values per leaf for the default tree", "[partial_sum_tree]") {
  // 1024 leaves, buckets of 4: 256 bucket sums, then prefix levels of 256, 32 and 8 values,
  // and the bitmap of deferred writes (one bit per bucket: four 64-bit words)
  const tree_f4 tree(1024);
  CHECK(tree.bytes() == (1024 + 256 + 256 + 32 + 8) * sizeof(float) + 4 * 8);
  CHECK(tree.bytes() == tree_f4::bytes_for(1024));
  // the paper's binary tree: N leaves, N bucket sums (B = 1), then N, N/2, ... prefixes
  const tree_f1 binary(8);
  CHECK(binary.bytes() == (8 + 8 + 8 + 4 + 2) * sizeof(float) + 8);
}
