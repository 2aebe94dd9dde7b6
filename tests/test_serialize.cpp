// save/load: exact round trips, and a loader that rejects truncated, corrupt and hostile files
// with a message instead of crashing or allocating without bound.
#include "smc/estimator.hpp"
#include "smc/random.hpp"
#include "smc/serialize.hpp"

#include "fields.hpp"

#include <catch2/catch.hpp>

#include <cstring>
#include <sstream>
#include <string>
#include <type_traits>
#include <vector>

using namespace smc;

namespace {
template <typename Spectrum>
radiance_cache<Spectrum> learned(int n) {
  radiance_cache_config c;
  c.threshold = 16.0;
  c.max_depth = 4;
  radiance_cache<Spectrum> cache(c);
  pcg32 rng(1, 1);
  for (int i = 0; i < n; ++i) {
    const glm::vec3 x =
        glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
    const glm::vec3 w = st_to_direction({rng.next_float(), rng.next_float()});
    const glm::vec3 L =
        smc_test::field(smc_test::field_kind::lobe, w) - glm::vec3(0.1f);  // some < 0
    if constexpr (std::is_same_v<Spectrum, float>)
      cache.template record<cv_order::linear>(x, w, L.x);
    else
      cache.template record<cv_order::linear>(x, w, L);
  }
  return cache;
}

std::string saved(const radiance_cache<glm::vec3>& cache) {
  std::ostringstream out;
  save(cache, out);
  return out.str();
}

radiance_cache<glm::vec3> load_string(const std::string& s, std::size_t limit = std::size_t(1)
                                                                                << 30) {
  std::istringstream in(s);
  return load<glm::vec3>(in, limit);
}

// Recomputes the trailing checksum, so a test can make a hostile file that passes it.
std::string with_checksum(std::string s) {
  const std::uint64_t h =
      detail::fnv1a(reinterpret_cast<const unsigned char*>(s.data()), s.size() - 8);
  for (int i = 0; i < 8; ++i) s[s.size() - 8 + std::size_t(i)] = char((h >> (8 * i)) & 0xff);
  return s;
}
void put_u32(std::string& s, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) s[at + std::size_t(i)] = char((v >> (8 * i)) & 0xff);
}
void put_f32(std::string& s, std::size_t at, float f) {
  std::uint32_t v;
  std::memcpy(&v, &f, 4);
  put_u32(s, at, v);
}
// Offsets in the format (serialize.hpp, version 4): header 8 + 12, config 24 + 8 + 4 + 4 + 8
// and the policy's 22, counters 40, counts 24 → nodes start at 154; a node is 16 bytes; a
// leaf's header 62 (17, then the policy's 45).
constexpr std::size_t kPolicyConfig = 8 + 12 + 24 + 8 + 4 + 4 + 8;
constexpr std::size_t kPolicyConfigBytes = 1 + 1 + 4 + 4 + 4 + 4 + 4;
constexpr std::size_t kNodes = kPolicyConfig + kPolicyConfigBytes + 40 + 24;
constexpr std::size_t kLeafHeaderV2 = 4 + 4 + 1 + 4 + 4;
constexpr std::size_t kLeafPolicyBytes = 1 + 4 + 4 + 36;
constexpr std::size_t kLeafHeader = kLeafHeaderV2 + kLeafPolicyBytes;

// A version 4 file rewritten as version 3 stored it: no blend (its ε_b in the config, its
// moments in the leaves); `uses_to_cache`: a leaf's blend use written as the cache.
std::string version3(const std::string& v4, std::size_t nodes, std::size_t leaves,
                     bool uses_to_cache) {
  auto get_u32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i)
      v |= std::uint32_t(static_cast<unsigned char>(v4[at + std::size_t(i)])) << (8 * i);
    return v;
  };
  const std::size_t blend = kPolicyConfig + kPolicyConfigBytes - 4;
  std::string out = v4.substr(0, blend);
  out += v4.substr(blend + 4, kNodes + 16 * nodes - blend - 4);
  std::size_t at = kNodes + 16 * nodes;
  for (std::size_t leaf = 0; leaf < leaves; ++leaf) {
    const std::uint64_t cells = std::uint64_t(get_u32(at)) * get_u32(at + 4);
    out += v4.substr(at, kLeafHeader - 12);  // all but the blend's three moments
    char& use = out[out.size() - (kLeafHeader - 12) + kLeafHeaderV2];
    if (uses_to_cache && use == char(vertex_use::blend)) use = char(vertex_use::cache);
    out += v4.substr(at + kLeafHeader, std::size_t(cells) * 20);
    at += kLeafHeader + std::size_t(cells) * 20;
  }
  REQUIRE(at + 8 == v4.size());
  out += std::string(8, '\0');
  put_u32(out, 8, 3);
  return with_checksum(out);
}

// A version 4 file rewritten as an older version stored it: `keep_dir_depth` (version 2) or not
// (1) the max directional depth, the residual moments with it; no vertex policy.
std::string older_version(const std::string& v3, std::size_t nodes, std::size_t leaves,
                          bool keep_dir_depth) {
  auto get_u32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i)
      v |= std::uint32_t(static_cast<unsigned char>(v3[at + std::size_t(i)])) << (8 * i);
    return v;
  };
  const std::size_t dir_depth = 8 + 12 + 24 + 8 + 4;
  std::string out = v3.substr(0, dir_depth);
  if (keep_dir_depth) out += v3.substr(dir_depth, 4);
  out += v3.substr(dir_depth + 4, kPolicyConfig - dir_depth - 4);  // the budget
  const std::size_t after = kPolicyConfig + kPolicyConfigBytes;
  out += v3.substr(after, kNodes + 16 * nodes - after);
  std::size_t at = kNodes + 16 * nodes;
  for (std::size_t leaf = 0; leaf < leaves; ++leaf) {
    const std::uint64_t cells = std::uint64_t(get_u32(at)) * get_u32(at + 4);
    out += v3.substr(at, keep_dir_depth ? kLeafHeaderV2 : 9);     // W, H, uniform (m2, count)
    out += v3.substr(at + kLeafHeader, std::size_t(cells) * 20);  // cells: c (3), q, C
    at += kLeafHeader + std::size_t(cells) * 20;
  }
  REQUIRE(at + 8 == v3.size());
  out += std::string(8, '\0');
  put_u32(out, 8, keep_dir_depth ? 2 : 1);
  return with_checksum(out);
}
}  // namespace

TEST_CASE("save then load gives identical stats and queries", "[serialize]") {
  const auto cache = learned<glm::vec3>(60000);
  REQUIRE(cache.stats().splits > 10);
  const auto back = load_string(saved(cache));
  const auto a = cache.stats(), b = back.stats();
  CHECK(a.depth == b.depth);
  CHECK(a.nodes == b.nodes);
  CHECK(a.leaves == b.leaves);
  CHECK(a.cells == b.cells);
  CHECK(a.records == b.records);
  CHECK(a.splits == b.splits);
  CHECK(a.bytes == b.bytes);
  pcg32 rng(2, 2);
  const isotropic_phase iso;
  const inscatter_estimator<is1_cv2> ea(cache), eb(back);
  bool same = true;
  for (int i = 0; i < 20000; ++i) {
    const glm::vec3 x =
        glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
    const glm::vec3 u{rng.next_float(), rng.next_float(), rng.next_float()};
    const auto sa = ea.begin(x, {0, 0, 1}, iso, u), sb = eb.begin(x, {0, 0, 1}, iso, u);
    same &= sa.wi == sb.wi && sa.pdf == sb.pdf && sa.G == sb.G &&
            sa.hint->cached_radiance == sb.hint->cached_radiance;
    const glm::vec3 w = st_to_direction({rng.next_float(), rng.next_float()});
    same &= cache.leaf(cache.leaf_at(x)).pdf(w) == back.leaf(back.leaf_at(x)).pdf(w);
    same &= cache.leaf(cache.leaf_at(x)).cached_radiance(w) ==
            back.leaf(back.leaf_at(x)).cached_radiance(w);
  }
  CHECK(same);
  // and the loaded cache keeps learning like the original
  auto c1 = cache;
  auto c2 = back;
  c1.record<cv_order::linear>({0.1f, 0.1f, 0.1f}, {0, 0, 1}, glm::vec3(2.0f));
  c2.record<cv_order::linear>({0.1f, 0.1f, 0.1f}, {0, 0, 1}, glm::vec3(2.0f));
  CHECK(c1.leaf(c1.leaf_at({0.1f, 0.1f, 0.1f})).mean() ==
        c2.leaf(c2.leaf_at({0.1f, 0.1f, 0.1f})).mean());
  // saving the loaded cache reproduces the file byte for byte
  CHECK(saved(back) == saved(cache));
}

TEST_CASE("a fresh cache and a mono cache round-trip", "[serialize]") {
  radiance_cache<glm::vec3> fresh(radiance_cache_config{});
  CHECK(load_string(saved(fresh)).stats().nodes == 1);
  const auto mono = learned<float>(20000);
  std::stringstream io;
  save(mono, io);
  const auto back = load<float>(io);
  CHECK(back.stats().cells == mono.stats().cells);
  std::stringstream io2;
  save(mono, io2);
  CHECK_THROWS_WITH(load<glm::vec3>(io2), Catch::Contains("spectrum"));  // wrong type
}

TEST_CASE("truncated files are rejected with a message", "[serialize]") {
  const std::string file = saved(learned<glm::vec3>(3000));
  for (std::size_t len = 0; len < file.size(); len += (len < 300 ? 1 : 97)) {
    INFO("length " << len);
    CHECK_THROWS_AS(load_string(file.substr(0, len)), serialize_error);
  }
  CHECK_THROWS_WITH(load_string(""), Catch::Contains("magic"));
}

TEST_CASE("corrupt files fail the checksum", "[serialize]") {
  const std::string file = saved(learned<glm::vec3>(3000));
  pcg32 rng(3, 3);
  for (int i = 0; i < 300; ++i) {
    std::string bad = file;
    const std::size_t at = 8 + rng.next_uint() % (bad.size() - 8);
    bad[at] = char(bad[at] ^ char(1 + rng.next_uint() % 255));
    CHECK_THROWS_AS(load_string(bad), serialize_error);
  }
  std::string bad = file;
  bad[bad.size() - 1] ^= 1;
  CHECK_THROWS_WITH(load_string(bad), Catch::Contains("checksum"));
}

TEST_CASE("hostile files with a valid checksum are rejected", "[serialize]") {
  const auto cache = learned<glm::vec3>(3000);
  REQUIRE(cache.stats().nodes >= 9);
  const std::string file = saved(cache);
  auto expect = [&](std::string s, const char* what) {
    INFO(what);
    CHECK_THROWS_WITH(load_string(with_checksum(std::move(s))), Catch::Contains(what));
  };
  std::string s = file;
  put_u32(s, 8, 99);  // version
  expect(s, "version");
  s = file;
  put_u32(s, kNodes, 5);  // root's first child not at a block of 8
  expect(s, "child index");
  s = file;
  put_u32(s, kNodes, 0x7fffffff);  // out of range
  expect(s, "child index");
  s = file;
  put_u32(s, kNodes + 16 + 8, 3);  // node 1's parent
  expect(s, "parent");
  s = file;
  put_u32(s, kNodes + 16 + 12, 7);  // node 1's depth
  expect(s, "depth");
  {  // a leaf shares another leaf's payload
    std::vector<std::uint32_t> leaves;
    for (std::uint32_t n = 0; n < cache.tree().nodes().size(); ++n)
      if (cache.tree().is_leaf(n)) leaves.push_back(n);
    s = file;
    put_u32(s, kNodes + 16 * leaves[1] + 4, cache.tree().nodes()[leaves[0]].payload);
    expect(s, "payload");
  }
  // a cycle: node 1 (a leaf) claims children 1..8, itself among them
  s = file;
  put_u32(s, kNodes + 16, 1);
  expect(s, "twice");
  // counts that promise more data than the file holds: no allocation, a message
  s = file;
  for (int i = 0; i < 8; ++i) s[kNodes - 24 + std::size_t(i)] = char(0xff);  // node count
  expect(s, "counts exceed");
  s = file;
  for (int i = 0; i < 8; ++i) s[kNodes - 8 + std::size_t(i)] = char(0x7f);  // cell count
  expect(s, "counts exceed");
  // values: the first leaf's first cell (after all nodes, then W, H, uniform, residual moment)
  const std::size_t nodes = cache.tree().nodes().size();
  const std::size_t cell0 = kNodes + 16 * nodes + kLeafHeader;
  s = file;
  put_f32(s, cell0, std::numeric_limits<float>::quiet_NaN());  // c.x
  expect(s, "non-finite");
  s = file;
  put_f32(s, cell0 + 12, -1.0f);  // q
  expect(s, "q < 0");
  s = file;
  {  // the first leaf's width and height swapped: as many cells, resolution ≠ depth
    const auto& shape = cache.tree().payloads()[0].shape();
    REQUIRE(shape.width != shape.height);
    put_u32(s, kNodes + 16 * nodes, shape.height);
    put_u32(s, kNodes + 16 * nodes + 4, shape.width);
  }
  expect(s, "resolution does not match");
  s = file;
  put_f32(s, kNodes + 16 * nodes + 9, -1.0f);  // the first leaf's residual moment
  expect(s, "residual moment");
  s = file;
  put_u32(s, 8 + 12 + 24 + 8 + 4, 40);  // max directional depth in the stored configuration
  expect(s, "max_directional_depth");
  s = file;
  put_u32(s, 8 + 12 + 24 + 8, 100);  // max depth in the stored configuration
  expect(s, "max_depth");
  // a zero counter in a refined leaf (the first leaf is a child of the root)
  s = file;
  put_u32(s, cell0 + 16, 0);
  expect(s, "zero counter");
}

TEST_CASE("the memory limit bounds what load reads", "[serialize]") {
  const std::string file = saved(learned<glm::vec3>(20000));
  CHECK_THROWS_WITH(load_string(file, file.size() / 2), Catch::Contains("memory limit"));
  CHECK_NOTHROW(load_string(file, file.size()));
}

TEST_CASE("version 1 and 2 files (no vertex policy, no directional depth) still load",
          "[serialize]") {
  const auto cache = learned<glm::vec3>(3000);
  const std::string v3 = saved(cache);
  const std::size_t nodes = cache.tree().nodes().size(), leaves = cache.tree().payloads().size();
  const glm::vec3 x(0.1f, 0.2f, 0.3f), w = glm::normalize(glm::vec3(1, 2, 3));
  for (const bool v2 : {false, true}) {
    const auto loaded = load_string(older_version(v3, nodes, leaves, v2));
    INFO("version " << (v2 ? 2 : 1));
    CHECK(loaded.stats().nodes == cache.stats().nodes);
    CHECK(loaded.stats().records == cache.stats().records);
    CHECK(loaded.leaf(loaded.leaf_at(x)).pdf(w) == cache.leaf(cache.leaf_at(x)).pdf(w));
    // no policy stored: the defaults, fresh leaves
    CHECK(loaded.config().policy.enabled);
    CHECK(loaded.leaf(loaded.leaf_at(x)).policy().count() == 0);
    CHECK(loaded.leaf(loaded.leaf_at(x)).choice().use == vertex_use::cache);
    if (v2) {
      CHECK(loaded.config().max_directional_depth == cache.config().max_directional_depth);
      CHECK(loaded.leaf(loaded.leaf_at(x)).residual_count() ==
            cache.leaf(cache.leaf_at(x)).residual_count());
    } else {
      CHECK(loaded.config().max_directional_depth == 12u);  // version 1: the coupled split
      CHECK(loaded.leaf(loaded.leaf_at(x)).residual_count() == 0);
    }
  }
}

// A learned cache whose leaf at x has 200 records with these policy terms (a policy state of
// its own).
radiance_cache<glm::vec3> with_policy_leaf(const glm::vec3& x, const policy_sample& terms) {
  auto cache = learned<glm::vec3>(3000);
  cache_record<glm::vec3> r{x, glm::vec3(0, 0, 1), glm::vec3(1.0f)};
  r.policy = terms;
  for (int i = 0; i < 200; ++i) REQUIRE(cache.record<cv_order::none>(r));
  return cache;
}

TEST_CASE("the vertex policy's settings, moments and choices round-trip", "[serialize]") {
  const glm::vec3 x(0.1f, 0.2f, 0.3f);
  auto cache = with_policy_leaf(x, {{{2.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}, {4.0f, 0.5f, 1.0f}}});
  REQUIRE(cache.leaf(cache.leaf_at(x)).choice().use == vertex_use::plain);
  const std::string file = saved(cache);
  const auto loaded = load_string(file);
  const auto& a = cache.leaf(cache.leaf_at(x));
  const auto& b = loaded.leaf(loaded.leaf_at(x));
  CHECK(b.choice().use == a.choice().use);
  CHECK(b.choice().beta == a.choice().beta);
  CHECK(b.policy().count() == a.policy().count());
  for (int s = 0; s < policy_densities; ++s)
    for (int j = 0; j < 3; ++j) CHECK(b.policy().mean(s, j) == a.policy().mean(s, j));
  CHECK(loaded.config().policy.hysteresis == cache.config().policy.hysteresis);
  CHECK(loaded.config().policy.blend == cache.config().policy.blend);
  CHECK(loaded.config().policy.window == cache.config().policy.window);
  // corrupt policy values with a valid checksum are refused with a message
  const std::size_t leaf0 = kNodes + 16 * cache.tree().nodes().size();
  std::string s = file;
  s[leaf0 + kLeafHeaderV2] = char(7);  // the first leaf's use
  CHECK_THROWS_WITH(load_string(with_checksum(s)), Catch::Contains("vertex-policy"));
  s = file;
  put_f32(s, leaf0 + kLeafHeaderV2 + 1, std::numeric_limits<float>::quiet_NaN());  // its β
  CHECK_THROWS_WITH(load_string(with_checksum(s)), Catch::Contains("vertex-policy"));
  s = file;
  put_f32(s, leaf0 + kLeafHeaderV2 + 9, -1.0f);  // its first moment a_0 < 0
  CHECK_THROWS_WITH(load_string(with_checksum(s)), Catch::Contains("vertex-policy"));
  s = file;
  s[kPolicyConfig + 1] = char(9);  // the flags
  CHECK_THROWS_WITH(load_string(with_checksum(s)), Catch::Contains("vertex-policy"));
  s = file;
  put_f32(s, kPolicyConfig + 14, 0.0f);  // explore = 0
  CHECK_THROWS_WITH(load_string(with_checksum(s)), Catch::Contains("explore"));
  s = file;
  put_f32(s, kPolicyConfig + 18, 1.5f);  // blend = 1.5
  CHECK_THROWS_WITH(load_string(with_checksum(s)), Catch::Contains("blend"));
  s = file;
  s[leaf0 + kLeafHeaderV2] = char(4);  // a use after blend
  CHECK_THROWS_WITH(load_string(with_checksum(s)), Catch::Contains("vertex-policy"));
  s = file;
  put_f32(s, leaf0 + kLeafHeaderV2 + 9 + 24, std::numeric_limits<float>::infinity());  // a_blend
  CHECK_THROWS_WITH(load_string(with_checksum(s)), Catch::Contains("vertex-policy"));
}

// Version 3 stored no blend: its moments load as the strategy mixture's (a tie the blend does
// not win), its ε_b as the default, and a blend use is refused.
TEST_CASE("version 3 files (no blend) still load", "[serialize]") {
  const glm::vec3 x(0.1f, 0.2f, 0.3f);
  auto cache = with_policy_leaf(x, {{{2.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}, {1.0f, 0.0f, 1.0f}}});
  REQUIRE(cache.leaf(cache.leaf_at(x)).choice().use == vertex_use::blend);
  const std::string v4 = saved(cache);
  const std::size_t nodes = cache.tree().nodes().size(), leaves = cache.tree().payloads().size();
  // the blend use itself is not in version 3
  CHECK_THROWS_WITH(load_string(version3(v4, nodes, leaves, false)),
                    Catch::Contains("vertex-policy"));
  const auto loaded = load_string(version3(v4, nodes, leaves, true));
  CHECK(loaded.config().policy.blend == vertex_policy_config{}.blend);
  const auto& b = loaded.leaf(loaded.leaf_at(x));
  CHECK(b.choice().use == vertex_use::cache);
  for (int j = 0; j < 3; ++j)
    CHECK(b.policy().mean(density_blend, j) == b.policy().mean(density_mixture, j));
  CHECK(b.policy().mean(density_lobe, 0) ==
        cache.leaf(cache.leaf_at(x)).policy().mean(density_lobe, 0));
}
