// smc-inspect: pictures of a saved radiance cache (the paper's Fig. 1) and its Table-1 stats.
//   <prefix>_g.png      the leaf at --point: the B-spline control variate g̃ as a lat-long map
//                       (s across, t down, RGB), with a colour bar of its scale;
//   <prefix>_pdf.png    the same leaf's PDF p(ω)·4π (1 = uniform), viridis, with a colour bar;
//   <prefix>_slice.png  the octree cut by the plane --axis = --value, coloured by leaf depth;
//   <prefix>_policy.png the same cut coloured by each leaf's vertex policy (vertex_policy.hpp):
//                       the cache blue, the blend (ε_b) cyan, lobe sampling green, plain MC red,
//                       brighter for a larger
//                       control weight β (plain: β = 0, dark red), grey while a leaf is young.
//
//   smc-inspect cache.smc [--point 0 0 0] [--axis z] [--value 0] [--prefix inspect] [--size 256]
#include "image.hpp"

#include <smc/serialize.hpp>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

namespace {

// A 3 × 5 bitmap font for the colour-bar labels: digits, '.', '-', 'e', '+'.
const char* glyph(char c) {
  switch (c) {
    case '0':
      return "111101101101111";
    case '1':
      return "010110010010111";
    case '2':
      return "111001111100111";
    case '3':
      return "111001111001111";
    case '4':
      return "101101111001001";
    case '5':
      return "111100111001111";
    case '6':
      return "111100111101111";
    case '7':
      return "111001001001001";
    case '8':
      return "111101111101111";
    case '9':
      return "111101111001111";
    case '.':
      return "000000000000010";
    case '-':
      return "000000111000000";
    case '+':
      return "000010111010000";
    case 'e':
      return "000111101110111";
    default:
      return "000000000000000";
  }
}

void text(render::image& img, int x, int y, const std::string& s, int scale = 2) {
  for (char c : s) {
    const char* g = glyph(c);
    for (int r = 0; r < 5; ++r)
      for (int q = 0; q < 3; ++q)
        if (g[r * 3 + q] == '1')
          for (int a = 0; a < scale; ++a)
            for (int b = 0; b < scale; ++b) {
              const int px = x + q * scale + a, py = y + r * scale + b;
              if (px >= 0 && py >= 0 && px < img.width && py < img.height)
                img.at(px, py) = glm::vec3(1.0f);
            }
    x += 4 * scale;
  }
}

// Viridis, a few control points interpolated (perceptually ordered, colour-blind safe).
glm::vec3 viridis(float t) {
  static const glm::vec3 c[] = {
      {0.267f, 0.005f, 0.329f}, {0.283f, 0.141f, 0.458f}, {0.254f, 0.265f, 0.530f},
      {0.207f, 0.372f, 0.553f}, {0.164f, 0.471f, 0.558f}, {0.128f, 0.567f, 0.551f},
      {0.135f, 0.659f, 0.518f}, {0.267f, 0.749f, 0.441f}, {0.478f, 0.821f, 0.318f},
      {0.741f, 0.873f, 0.150f}, {0.993f, 0.906f, 0.144f}};
  t = std::clamp(t, 0.0f, 1.0f) * 10.0f;
  const int i = std::min(9, int(t));
  const glm::vec3 v = c[i] + (c[i + 1] - c[i]) * (t - float(i));
  return v * v;  // the table is sRGB-ish; the PNG writer encodes linear values
}

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3g", v);
  return buf;
}

// A map of w × h plus a vertical colour bar on the right labelled lo and hi.
render::image with_bar(const render::image& map, float lo, float hi, bool scalar) {
  render::image out(map.width + 90, std::max(map.height, 60));
  for (int y = 0; y < map.height; ++y)
    for (int x = 0; x < map.width; ++x) out.at(x, y) = map.at(x, y);
  for (int y = 0; y < map.height; ++y) {
    const float t = 1.0f - float(y) / float(std::max(1, map.height - 1));
    for (int x = map.width + 8; x < map.width + 24; ++x)
      out.at(x, y) = scalar ? viridis(t) : glm::vec3(t * t);
  }
  text(out, map.width + 28, 0, number(hi));
  text(out, map.width + 28, map.height - 10, number(lo));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"smc-inspect: pictures and statistics of a saved SMC radiance cache"};
  std::string path, prefix = "inspect", axis = "z";
  std::vector<float> point{0.0f, 0.0f, 0.0f};
  float value = 0.0f;
  int size = 256;
  app.add_option("cache", path, "a file written by smc::save (smc-render --save-cache)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--point", point, "the leaf to draw")->expected(3);
  app.add_option("--axis", axis, "slice plane normal")->check(CLI::IsMember({"x", "y", "z"}));
  app.add_option("--value", value, "slice plane position");
  app.add_option("--prefix", prefix, "output file prefix");
  app.add_option("--size", size, "map width in pixels")->check(CLI::Range(16, 4096));
  CLI11_PARSE(app, argc, argv);
  try {
    std::ifstream in(path, std::ios::binary);
    const auto cache = smc::load<glm::vec3>(in, std::size_t(8) << 30);
    const auto st = cache.stats();
    std::printf(
        "%s\n  criterion T %.0f | depth %u | nodes %zu | leaves %zu | cells %llu | memory %.2f MB "
        "(%.1f B/cell)\n",
        path.c_str(), cache.config().threshold, st.depth, st.nodes, st.leaves,
        static_cast<unsigned long long>(st.cells), double(st.bytes) / 1e6,
        double(st.bytes) / double(st.cells));
    std::printf("  records %llu, splits %llu, refused (depth/budget) %llu/%llu, rejected %llu\n",
                static_cast<unsigned long long>(st.records),
                static_cast<unsigned long long>(st.splits),
                static_cast<unsigned long long>(st.refused_depth),
                static_cast<unsigned long long>(st.refused_budget),
                static_cast<unsigned long long>(st.rejected_records));

    const glm::vec3 x(point[0], point[1], point[2]);
    const auto n = cache.leaf_at(x);
    const auto& leaf = cache.leaf(n);
    const int w = size, h = size / 2;
    render::image g(w, h), p(w, h);
    float g_max = 0.0f, p_lo = 1e30f, p_hi = 0.0f;
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        const glm::vec2 uv{(float(i) + 0.5f) / float(w), (float(j) + 0.5f) / float(h)};
        g.at(i, j) = leaf.cached_radiance_at(uv);
        g_max = std::max({g_max, g.at(i, j).x, g.at(i, j).y, g.at(i, j).z});
        const float v = leaf.pdf(smc::st_to_direction(uv)) * smc::four_pi;
        p.at(i, j) = glm::vec3(v);
        p_lo = std::min(p_lo, v);
        p_hi = std::max(p_hi, v);
      }
    for (auto& v : g.pixels) v = glm::max(v, glm::vec3(0.0f)) / std::max(g_max, 1e-20f);
    for (auto& v : p.pixels) v = viridis((v.x - p_lo) / std::max(p_hi - p_lo, 1e-20f));
    render::write_png(with_bar(g, 0.0f, g_max, false), prefix + "_g.png");
    render::write_png(with_bar(p, p_lo, p_hi, true), prefix + "_pdf.png");
    std::printf(
        "  leaf %u at (%g, %g, %g): depth %u, %ux%u cells, G = (%.4g, %.4g, %.4g), p*4pi in [%.3g, "
        "%.3g]\n",
        n, x.x, x.y, x.z, cache.tree().depth(n), leaf.shape().width, leaf.shape().height,
        leaf.mean().x, leaf.mean().y, leaf.mean().z, p_lo, p_hi);

    // the slice: leaf depth over the plane, leaf borders darkened
    const int a = axis == "x" ? 0 : (axis == "y" ? 1 : 2), u_axis = (a + 1) % 3,
              v_axis = (a + 2) % 3;
    const smc::aabb& b = cache.config().bounds;
    render::image slice(size, size);
    std::vector<std::uint32_t> ids(std::size_t(size) * std::size_t(size));
    const float max_depth = float(std::max(1u, st.depth));
    render::image policy(size, size);
    const auto& pc = cache.config().policy;
    std::uint64_t uses[5] = {0, 0, 0, 0, 0};  // cache, lobe, plain, blend, young (leaves)
    double beta_sum = 0.0;
    cache.tree().for_each_leaf([&](std::uint32_t, const smc::directional_cache<glm::vec3>& l) {
      const bool young = l.policy().count() < pc.min_count;
      ++uses[young ? 4 : int(l.choice().use)];
      beta_sum += double(l.choice().beta);
    });
    for (int j = 0; j < size; ++j)
      for (int i = 0; i < size; ++i) {
        glm::vec3 q;
        q[a] = value;
        q[u_axis] = b.lower[u_axis] + (float(i) + 0.5f) / float(size) * b.extent()[u_axis];
        q[v_axis] = b.upper[v_axis] - (float(j) + 0.5f) / float(size) * b.extent()[v_axis];
        const auto leaf_id = cache.leaf_at(q);
        ids[std::size_t(j) * std::size_t(size) + std::size_t(i)] = leaf_id;
        slice.at(i, j) = viridis(float(cache.tree().depth(leaf_id)) / max_depth);
        const auto& l = cache.leaf(leaf_id);
        const float shade = 0.35f + 0.65f * l.choice().beta;
        const glm::vec3 colour =
            l.policy().count() < pc.min_count          ? glm::vec3(0.5f)
            : l.choice().use == smc::vertex_use::cache ? glm::vec3(0.15f, 0.35f, 1.0f) * shade
            : l.choice().use == smc::vertex_use::blend ? glm::vec3(0.1f, 0.85f, 0.9f) * shade
            : l.choice().use == smc::vertex_use::lobe_sampling ? glm::vec3(0.1f, 0.9f, 0.2f) * shade
                                                               : glm::vec3(0.45f, 0.05f, 0.05f);
        policy.at(i, j) = colour;
      }
    for (int j = 1; j < size; ++j)
      for (int i = 1; i < size; ++i) {
        const auto id = ids[std::size_t(j) * std::size_t(size) + std::size_t(i)];
        if (id != ids[std::size_t(j - 1) * std::size_t(size) + std::size_t(i)] ||
            id != ids[std::size_t(j) * std::size_t(size) + std::size_t(i - 1)]) {
          slice.at(i, j) *= 0.25f;
          policy.at(i, j) *= 0.25f;
        }
      }
    render::write_png(with_bar(slice, 0.0f, max_depth, true), prefix + "_slice.png");
    render::write_png(policy, prefix + "_policy.png");
    const double leaves = double(st.leaves);
    std::printf(
        "  vertex policy (%s): leaves cache %.1f%%, blend %.1f%%, lobe sampling %.1f%%, plain "
        "%.1f%%, young %.1f%%; mean beta %.3f\n",
        pc.enabled ? "on" : "off", 100.0 * double(uses[0]) / leaves,
        100.0 * double(uses[3]) / leaves, 100.0 * double(uses[1]) / leaves,
        100.0 * double(uses[2]) / leaves, 100.0 * double(uses[4]) / leaves, beta_sum / leaves);
    std::printf("  wrote %s_g.png, %s_pdf.png, %s_slice.png, %s_policy.png\n", prefix.c_str(),
                prefix.c_str(), prefix.c_str(), prefix.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smc-inspect: %s\n", e.what());
    return 1;
  }
  return 0;
}
