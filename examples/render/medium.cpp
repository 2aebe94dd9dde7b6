#include "medium.hpp"

#include <nanovdb/NanoVDB.h>
#include <nanovdb/util/GridBuilder.h>
#include <nanovdb/util/IO.h>
#include <glm/common.hpp>
#include <glm/geometric.hpp>

#include <cmath>
#include <stdexcept>

namespace render {

namespace {

// A lattice value in [0, 1) from a hash of (cell, seed) (the finaliser of splitmix64).
float lattice(int x, int y, int z, std::uint32_t seed) {
  std::uint64_t h = std::uint64_t(std::uint32_t(x)) * 0x9e3779b97f4a7c15ULL ^
                    std::uint64_t(std::uint32_t(y)) * 0xc2b2ae3d27d4eb4fULL ^
                    std::uint64_t(std::uint32_t(z)) * 0x165667b19e3779f9ULL ^
                    std::uint64_t(seed) * 0x27d4eb2f165667c5ULL;
  h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ULL;
  h = (h ^ (h >> 27)) * 0x94d049bb133111ebULL;
  h ^= h >> 31;
  return float(h >> 40) * (1.0f / 16777216.0f);
}

float value_noise(glm::vec3 p, std::uint32_t seed) {
  const glm::vec3 f = glm::floor(p), w = p - f;
  const glm::vec3 s = w * w * (3.0f - 2.0f * w);  // smoothstep
  const int x = int(f.x), y = int(f.y), z = int(f.z);
  float c[2][2][2];
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j)
      for (int k = 0; k < 2; ++k) c[i][j][k] = lattice(x + i, y + j, z + k, seed);
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  const float c00 = lerp(c[0][0][0], c[1][0][0], s.x), c10 = lerp(c[0][1][0], c[1][1][0], s.x);
  const float c01 = lerp(c[0][0][1], c[1][0][1], s.x), c11 = lerp(c[0][1][1], c[1][1][1], s.x);
  return lerp(lerp(c00, c10, s.y), lerp(c01, c11, s.y), s.z);
}

}  // namespace

std::vector<float> procedural_cloud(int res, std::uint32_t seed) {
  if (res < 1 || res > 1024) throw std::invalid_argument("cloud: resolution must be 1 … 1024");
  std::vector<float> d(std::size_t(res) * std::size_t(res) * std::size_t(res));
  std::size_t i = 0;
  for (int z = 0; z < res; ++z)
    for (int y = 0; y < res; ++y)
      for (int x = 0; x < res; ++x, ++i) {
        const glm::vec3 p = (glm::vec3(x, y, z) + 0.5f) / float(res) * 2.0f - 1.0f;
        // fBm: 5 octaves, lacunarity 2, gain ½, in [0, 1)
        float n = 0.0f, amp = 0.5f, norm = 0.0f;
        glm::vec3 q = p * 2.2f;
        for (int o = 0; o < 5; ++o, amp *= 0.5f, q *= 2.0f) {
          n += amp * value_noise(q, seed + std::uint32_t(o));
          norm += amp;
        }
        n /= norm;
        // a flattened ellipsoid with a flatter base; the noise erodes its rim
        const glm::vec3 e = p / glm::vec3(0.95f, 0.7f, 0.95f);
        const float shape = 1.0f - glm::length(glm::vec3(e.x, e.y < 0.0f ? 1.6f * e.y : e.y, e.z));
        const float v = 2.5f * (shape + 0.65f * (n - 0.5f)) - 0.05f;
        d[i] = v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f;
      }
  return d;
}

voxel_data read_nanovdb(const std::string& path, const std::string& grid) {
  nanovdb::GridHandle<nanovdb::HostBuffer> handle;
  try {
    handle = grid.empty() ? nanovdb::io::readGrid<nanovdb::HostBuffer>(path)
                          : nanovdb::io::readGrid<nanovdb::HostBuffer>(path, grid);
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot read the NanoVDB file " + path + ": " + e.what());
  }
  if (!handle) throw std::runtime_error(path + ": no grid named '" + grid + "'");
  const nanovdb::FloatGrid* g = handle.grid<float>();
  if (!g) throw std::runtime_error(path + ": the grid is not a float grid");
  const auto box = g->indexBBox();
  if (box.empty()) throw std::runtime_error(path + ": the grid has no active voxels");
  const nanovdb::Coord lo = box.min(), dim = box.dim();
  voxel_data out;
  out.resolution = {dim[0], dim[1], dim[2]};
  for (int a = 0; a < 3; ++a)
    if (out.resolution[a] < 1 || out.resolution[a] > 1024)
      throw std::runtime_error(path + ": the active box must be 1 … 1024 voxels per axis");
  if (std::uint64_t(dim[0]) * std::uint64_t(dim[1]) * std::uint64_t(dim[2]) > (1ull << 26))
    throw std::runtime_error(path + ": the active box holds more than 2^26 voxels (256 MiB)");
  out.values.resize(std::size_t(dim[0]) * std::size_t(dim[1]) * std::size_t(dim[2]));
  auto acc = g->getAccessor();
  std::size_t i = 0;
  for (int z = 0; z < dim[2]; ++z)
    for (int y = 0; y < dim[1]; ++y)
      for (int x = 0; x < dim[0]; ++x, ++i) {
        const float v = acc.getValue(nanovdb::Coord(lo[0] + x, lo[1] + y, lo[2] + z));
        if (!(v >= 0.0f) || !std::isfinite(v))
          throw std::runtime_error(path + ": densities must be finite and >= 0 (voxel " +
                                   std::to_string(lo[0] + x) + "," + std::to_string(lo[1] + y) +
                                   "," + std::to_string(lo[2] + z) + ")");
        out.values[i] = v;
      }
  return out;
}

void write_nanovdb(const std::string& path, const std::string& grid, const voxel_data& data) {
  const glm::ivec3 n = data.resolution;
  if (n.x < 1 || n.y < 1 || n.z < 1 ||
      data.values.size() != std::size_t(n.x) * std::size_t(n.y) * std::size_t(n.z))
    throw std::invalid_argument("write_nanovdb: the values do not fill the resolution");
  nanovdb::GridBuilder<float> builder(0.0f, nanovdb::GridClass::FogVolume);
  auto acc = builder.getAccessor();
  std::size_t i = 0;
  for (int z = 0; z < data.resolution.z; ++z)
    for (int y = 0; y < data.resolution.y; ++y)
      for (int x = 0; x < data.resolution.x; ++x, ++i)
        acc.setValue(nanovdb::Coord(x, y, z), data.values[i]);  // active: the box is kept
  auto handle = builder.getHandle<>(1.0, nanovdb::Vec3d(0.0), grid);
  nanovdb::io::writeGrid(path, handle);
}

}  // namespace render
