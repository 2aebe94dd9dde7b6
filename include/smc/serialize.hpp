// Saving and loading a radiance cache: a versioned, little-endian binary format whose loader
// trusts nothing (warm starts, reuse across frames, inspection).
//
// Layout (all integers and floats little-endian, IEEE-754):
//   magic "SMCCACHE" | u32 version (4) | u32 channels | u32 scalar bytes (4 or 8)
//   config: f32 × 6 bounds, f64 threshold, u32 max depth, u32 max directional depth,
//           u64 memory budget,
//           policy: u8 enabled, u8 flags (1 learn β, 2 lobe sampling, 4 plain), u32 min count,
//           u32 window, f32 hysteresis, f32 explore, f32 blend
//   counters: u64 records, splits, refused depth, refused budget, rejected
//   u64 nodes | u64 leaves | u64 cells
//   nodes × {u32 first child, u32 payload, u32 parent, u32 depth}
//   leaves × {u32 W, u32 H, u8 uniform, f32 residual moment, u32 its count,
//             u8 vertex use, f32 β, u32 policy count, f32 × 9 policy moments (3 densities),
//             cells × {scalar c[channels], scalar q, u32 C}}
//   u64 FNV-1a checksum of every byte before it
// Version 3 files (no blend: ε_b the default, its moments the strategy mixture's), version 2
// files (no vertex policy: the defaults, fresh leaves) and version 1 files (no directional
// depth: 12, the coupled split; no residual moments) still load.
// load() reads at most `memory_limit` bytes, checks every count against the bytes that remain
// before allocating, then the checksum, the tree structure (octree::from_parts), the values
// and the leaf resolutions (radiance_cache's validating constructor). Any violation throws
// smc::serialize_error with a message; no input can crash it, and what it allocates is bounded
// by a small multiple of the bytes actually read (so of memory_limit).
#pragma once

#include "smc/radiance_cache.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <istream>
#include <limits>
#include <ostream>
#include <stdexcept>
#include <string>
#include <vector>

namespace smc {

struct serialize_error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

namespace detail {

inline constexpr char cache_magic[8] = {'S', 'M', 'C', 'C', 'A', 'C', 'H', 'E'};
inline constexpr std::uint32_t cache_version = 4;

inline std::uint64_t fnv1a(const unsigned char* p, std::size_t n) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 0x100000001b3ULL;
  return h;
}

class byte_writer {
 public:
  template <typename T>
  void put(T v) {  // integers and floats, little-endian whatever the host
    static_assert(std::is_arithmetic_v<T>, "arithmetic only");
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (!host_little()) std::reverse(b, b + sizeof(T));
    bytes_.insert(bytes_.end(), b, b + sizeof(T));
  }
  void raw(const char* p, std::size_t n) { bytes_.insert(bytes_.end(), p, p + n); }
  std::vector<unsigned char>& bytes() { return bytes_; }

 private:
  static bool host_little() {
    const std::uint16_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
  }
  std::vector<unsigned char> bytes_;
};

class byte_reader {
 public:
  byte_reader(const unsigned char* p, std::size_t n) : p_(p), n_(n) {}
  template <typename T>
  T get() {
    need(sizeof(T), "a field");
    unsigned char b[sizeof(T)];
    std::memcpy(b, p_ + at_, sizeof(T));
    const std::uint16_t one = 1;
    unsigned char little;
    std::memcpy(&little, &one, 1);
    if (little != 1) std::reverse(b, b + sizeof(T));
    at_ += sizeof(T);
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
  }
  void need(std::uint64_t bytes, const char* what) const {
    if (bytes > n_ - at_)
      throw serialize_error(std::string("smc::load: truncated or corrupt file (") + what + ")");
  }
  std::size_t remaining() const { return n_ - at_; }
  std::size_t position() const { return at_; }
  const unsigned char* data() const { return p_; }

 private:
  const unsigned char* p_;
  std::size_t n_, at_ = 0;
};

}  // namespace detail

template <typename Spectrum>
void save(const radiance_cache<Spectrum>& cache, std::ostream& out) {
  using scalar = scalar_of<Spectrum>;
  using traits = spectrum_traits<Spectrum>;
  detail::byte_writer w;
  w.raw(detail::cache_magic, 8);
  w.put(detail::cache_version);
  w.put(std::uint32_t(traits::channels));
  w.put(std::uint32_t(sizeof(scalar)));
  const auto& cfg = cache.config();
  for (int a = 0; a < 3; ++a) w.put(float(cfg.bounds.lower[a]));
  for (int a = 0; a < 3; ++a) w.put(float(cfg.bounds.upper[a]));
  w.put(double(cfg.threshold));
  w.put(std::uint32_t(cfg.max_depth));
  w.put(std::uint32_t(cfg.max_directional_depth));
  w.put(std::uint64_t(cfg.memory_budget));
  const vertex_policy_config& pc = cfg.policy;
  w.put(std::uint8_t(pc.enabled ? 1 : 0));
  w.put(std::uint8_t((pc.learn_beta ? 1 : 0) | (pc.lobe_sampling ? 2 : 0) | (pc.plain ? 4 : 0)));
  w.put(std::uint32_t(pc.min_count));
  w.put(std::uint32_t(pc.window));
  w.put(float(pc.hysteresis));
  w.put(float(pc.explore));
  w.put(float(pc.blend));
  const auto c = cache.state_counters();
  for (std::uint64_t v : {c.records, c.splits, c.refused_depth, c.refused_budget, c.rejected})
    w.put(v);
  const auto& nodes = cache.tree().nodes();
  const auto& leaves = cache.tree().payloads();
  std::uint64_t cells = 0;
  for (const auto& l : leaves) cells += l.cells();
  w.put(std::uint64_t(nodes.size()));
  w.put(std::uint64_t(leaves.size()));
  w.put(cells);
  for (const auto& n : nodes) {
    w.put(std::uint32_t(n.first_child));
    w.put(std::uint32_t(n.payload));
    w.put(std::uint32_t(n.parent));
    w.put(std::uint32_t(n.depth));
  }
  for (const auto& l : leaves) {
    w.put(l.shape().width);
    w.put(l.shape().height);
    w.put(std::uint8_t(l.forced_uniform_pdf() ? 1 : 0));
    w.put(float(l.residual_second_moment()));
    w.put(std::uint32_t(l.residual_count()));
    w.put(std::uint8_t(l.choice().use));
    w.put(float(l.choice().beta));
    w.put(std::uint32_t(l.policy().count()));
    for (int s = 0; s < policy_densities; ++s)
      for (int j = 0; j < 3; ++j) w.put(float(l.policy().mean(s, j)));
    for (std::uint32_t k = 0; k < l.cells(); ++k) {
      for (int ch = 0; ch < traits::channels; ++ch)
        w.put(scalar(traits::get(l.coefficient(k), ch)));
      w.put(scalar(l.pdf_coefficient(k)));
      w.put(std::uint32_t(l.counter(k)));
    }
  }
  const std::uint64_t sum = detail::fnv1a(w.bytes().data(), w.bytes().size());
  w.put(sum);
  out.write(reinterpret_cast<const char*>(w.bytes().data()), std::streamsize(w.bytes().size()));
  if (!out) throw serialize_error("smc::save: write failed");
}

// Reads a cache saved by save() for the same spectrum type. memory_limit bounds the bytes read
// (the file) and so the cache built from them.
template <typename Spectrum = glm::vec3>
radiance_cache<Spectrum> load(std::istream& in, std::size_t memory_limit = std::size_t(1) << 30) {
  using scalar = scalar_of<Spectrum>;
  using traits = spectrum_traits<Spectrum>;
  using cache_t = radiance_cache<Spectrum>;
  using leaf_t = typename cache_t::leaf_cache;
  // read at most memory_limit + 1 bytes, in chunks: a hostile length cannot make us allocate
  std::vector<unsigned char> bytes;
  char chunk[1 << 16];
  while (in) {
    in.read(chunk, sizeof(chunk));
    const auto got = std::size_t(in.gcount());
    if (bytes.size() + got > memory_limit)
      throw serialize_error("smc::load: the file exceeds the memory limit");
    bytes.insert(bytes.end(), chunk, chunk + got);
  }
  if (bytes.size() < 8 + 8 || std::memcmp(bytes.data(), detail::cache_magic, 8) != 0)
    throw serialize_error("smc::load: not an smc radiance cache (bad magic)");
  detail::byte_reader r(bytes.data(), bytes.size() - 8);
  {  // checksum first: corrupt data is reported as such before it is parsed
    detail::byte_reader tail(bytes.data() + bytes.size() - 8, 8);
    if (tail.get<std::uint64_t>() != detail::fnv1a(bytes.data(), bytes.size() - 8))
      throw serialize_error("smc::load: checksum mismatch (corrupt or truncated file)");
  }
  for (int i = 0; i < 8; ++i) r.get<std::uint8_t>();
  const auto version = r.get<std::uint32_t>();
  if (version < 1 || version > detail::cache_version)
    throw serialize_error("smc::load: unsupported format version " + std::to_string(version));
  const auto channels = r.get<std::uint32_t>(), scalar_bytes = r.get<std::uint32_t>();
  if (channels != std::uint32_t(traits::channels) || scalar_bytes != sizeof(scalar))
    throw serialize_error("smc::load: the file's spectrum (" + std::to_string(channels) +
                          " channels of " + std::to_string(scalar_bytes) +
                          " bytes) differs from the requested type");
  radiance_cache_config cfg;
  for (int a = 0; a < 3; ++a) cfg.bounds.lower[a] = r.get<float>();
  for (int a = 0; a < 3; ++a) cfg.bounds.upper[a] = r.get<float>();
  cfg.threshold = r.get<double>();
  cfg.max_depth = r.get<std::uint32_t>();
  // version 1 predates the directional cap: its caches split in 5D at every depth
  cfg.max_directional_depth = version >= 2 ? r.get<std::uint32_t>() : 12u;
  const auto budget = r.get<std::uint64_t>();
  if (budget > std::numeric_limits<std::size_t>::max())
    throw serialize_error("smc::load: memory budget too large");
  cfg.memory_budget = std::size_t(budget);
  if (version >= 3) {
    const auto enabled = r.get<std::uint8_t>(), flags = r.get<std::uint8_t>();
    if (enabled > 1 || flags > 7)
      throw serialize_error("smc::load: stored configuration: invalid vertex-policy flags");
    cfg.policy.enabled = enabled == 1;
    cfg.policy.learn_beta = (flags & 1) != 0;
    cfg.policy.lobe_sampling = (flags & 2) != 0;
    cfg.policy.plain = (flags & 4) != 0;
    cfg.policy.min_count = r.get<std::uint32_t>();
    cfg.policy.window = r.get<std::uint32_t>();
    cfg.policy.hysteresis = r.get<float>();
    cfg.policy.explore = r.get<float>();
    if (version >= 4) cfg.policy.blend = r.get<float>();
  }
  try {
    cfg.validate();
  } catch (const std::invalid_argument& e) {
    throw serialize_error(std::string("smc::load: stored configuration: ") + e.what());
  }
  typename cache_t::counters counters;
  counters.records = r.get<std::uint64_t>();
  counters.splits = r.get<std::uint64_t>();
  counters.refused_depth = r.get<std::uint64_t>();
  counters.refused_budget = r.get<std::uint64_t>();
  counters.rejected = r.get<std::uint64_t>();
  const auto node_count = r.get<std::uint64_t>(), leaf_count = r.get<std::uint64_t>(),
             cells = r.get<std::uint64_t>();
  // sizes against the bytes that remain, before any allocation
  const std::uint64_t cell_bytes = std::uint64_t(traits::channels + 1) * sizeof(scalar) + 4;
  const std::uint64_t leaf_bytes =  // leaf header
      version >= 4   ? 62
      : version >= 3 ? 50
                     : (version >= 2 ? 17 : 9);
  if (node_count == 0 || node_count > r.remaining() / 16 ||
      leaf_count > r.remaining() / leaf_bytes || leaf_count > node_count ||
      cells > r.remaining() / cell_bytes)
    throw serialize_error("smc::load: counts exceed the file's size (corrupt or hostile file)");
  r.need(node_count * 16 + leaf_count * leaf_bytes + cells * cell_bytes, "the node and cell data");
  std::vector<typename cache_t::tree_type::node> nodes(node_count);
  for (auto& n : nodes) {
    n.first_child = r.get<std::uint32_t>();
    n.payload = r.get<std::uint32_t>();
    n.parent = r.get<std::uint32_t>();
    n.depth = r.get<std::uint32_t>();
  }
  std::vector<leaf_t> leaves;  // grown as leaves are read: each consumes file bytes
  std::uint64_t cells_read = 0;
  for (std::uint64_t i = 0; i < leaf_count; ++i) {
    const grid_shape shape{r.get<std::uint32_t>(), r.get<std::uint32_t>()};
    const auto uniform = r.get<std::uint8_t>();
    float m2 = 0.0f;
    std::uint32_t m2_count = 0;
    if (version >= 2) {
      m2 = r.get<float>();
      m2_count = r.get<std::uint32_t>();
      if (!(m2 >= 0.0f) || !std::isfinite(m2))
        throw serialize_error("smc::load: a leaf's residual moment is negative or not finite");
    }
    vertex_choice choice{};
    policy_moments policy;
    if (version >= 3) {
      const auto use = r.get<std::uint8_t>();
      choice.beta = r.get<float>();
      const auto count = r.get<std::uint32_t>();
      float m[policy_densities][3];
      const int stored = version >= 4 ? policy_densities : density_blend;
      for (int d = 0; d < stored; ++d)
        for (float& v : m[d]) v = r.get<float>();
      for (int d = stored; d < policy_densities; ++d)  // as the strategy's: a tie, not chosen
        for (int j = 0; j < 3; ++j) m[d][j] = m[density_mixture][j];
      const auto last = version >= 4 ? vertex_use::blend : vertex_use::plain;
      if (use > std::uint8_t(last) || !(choice.beta >= 0.0f && choice.beta <= 1.0f))
        throw serialize_error("smc::load: a leaf's vertex-policy choice is invalid");
      choice.use = vertex_use(use);
      if (!policy.assign(m, count))
        throw serialize_error("smc::load: a leaf's vertex-policy moments are invalid");
    }
    const std::uint64_t n = std::uint64_t(shape.width) * shape.height;
    if (shape.width == 0 || shape.height == 0 || n > cells - cells_read || uniform > 1)
      throw serialize_error("smc::load: a leaf's shape is invalid or exceeds the cell count");
    r.need(n * cell_bytes, "a leaf's cells");
    cells_read += n;
    std::vector<Spectrum> c(n);
    std::vector<scalar> q(n);
    std::vector<std::uint32_t> counts(n);
    for (std::uint64_t k = 0; k < n; ++k) {
      for (int ch = 0; ch < traits::channels; ++ch) traits::set(c[k], ch, r.get<scalar>());
      q[k] = r.get<scalar>();
      counts[k] = r.get<std::uint32_t>();
    }
    try {
      leaves.push_back(leaf_t::from_cells(shape, c, q, counts, uniform == 1));
      leaves.back().set_residual_moment(m2, m2_count);
      leaves.back().set_policy(policy, policy_moments::allowed(choice, cfg.policy));
    } catch (const std::invalid_argument& e) {
      throw serialize_error(std::string("smc::load: leaf ") + std::to_string(i) + ": " + e.what());
    }
  }
  if (cells_read != cells || r.remaining() != 0)
    throw serialize_error("smc::load: the cell count or the file length is inconsistent");
  try {
    auto tree = cache_t::tree_type::from_parts(cfg.bounds, std::move(nodes), std::move(leaves));
    return cache_t(cfg, std::move(tree), counters);
  } catch (const std::invalid_argument& e) {
    throw serialize_error(std::string("smc::load: ") + e.what());
  }
}

}  // namespace smc
