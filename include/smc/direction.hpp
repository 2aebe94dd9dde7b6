// The (s, t) parameterisation of directions (§4.1; method.md, "Directions").
//
//   θ from +z, φ = atan2(y, x) wrapped into [0, 2π);
//   s = φ / 2π ∈ [0, 1),  t = (1 - cos θ) / 2 ∈ [0, 1],  dω = 4π ds dt (equal solid angle).
//
// A W × H grid has W columns in s and H rows in t; cell (i, j) covers
// [i/W, (i+1)/W) × [j/H, (j+1)/H) and has solid angle 4π / (W·H). Cells are numbered
// row-major: k = j·W + i.
//
// Robustness: direction_to_st() normalises its argument, so |ω| = 1 ± ε is fine; a zero,
// NaN or infinite direction maps to st = (0, 0.5) (documented, never out of range).
// cell_of() clamps, so even a hand-made st outside [0, 1] gives a valid cell.
#pragma once

#include "smc/math.hpp"

#include <glm/geometric.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include <cassert>
#include <cmath>
#include <cstdint>

namespace smc {

inline constexpr float pi = 3.14159265358979323846f;
inline constexpr float two_pi = 2.0f * pi;
inline constexpr float four_pi = 4.0f * pi;
inline constexpr float inv_pi = 1.0f / pi;
inline constexpr float inv_four_pi = 1.0f / four_pi;
inline constexpr float one_minus_epsilon = 0x1.fffffep-1f;  // largest float below 1

// Direction → (s, t). Accurate near both poles: for z > 0, 1 - cos θ is computed as
// (x² + y²) / (1 + z), which does not cancel.
inline glm::vec2 direction_to_st(const glm::vec3& w) {
  const float len2 = glm::dot(w, w);
  if (!(len2 > 0.0f) || !std::isfinite(len2)) return {0.0f, 0.5f};
  const glm::vec3 d = w / std::sqrt(len2);
  const float z = d.z < -1.0f ? -1.0f : (d.z > 1.0f ? 1.0f : d.z);
  const float r2 = d.x * d.x + d.y * d.y;
  float t = z > 0.0f ? 0.5f * r2 / (1.0f + z) : 0.5f * (1.0f - z);
  t = t > 1.0f ? 1.0f : t;
  const float s = atan2_turns(d.y, d.x);  // φ/2π ∈ [0, 1), 0 at the poles; s → 1 wraps to 0
  return {s, t};
}

// A unit vector along w; a zero or non-finite w becomes +z (documented in robustness.md).
inline glm::vec3 safe_normalize(const glm::vec3& w) {
  const float len2 = glm::dot(w, w);
  if (!(len2 > 0.0f) || !std::isfinite(len2)) return {0.0f, 0.0f, 1.0f};
  return w / std::sqrt(len2);
}

// (s, t) → unit direction. sin θ = 2·sqrt(t(1 - t)) is exact at both poles.
inline glm::vec3 st_to_direction(const glm::vec2& st) {
  const float cos_theta = 1.0f - 2.0f * st.y;
  const float tt = st.y * (1.0f - st.y);
  const float sin_theta = 2.0f * std::sqrt(tt > 0.0f ? tt : 0.0f);
  const float phi = two_pi * st.x;
  return {sin_theta * std::cos(phi), sin_theta * std::sin(phi), cos_theta};
}

// A W × H directional grid's shape. W ≥ 1, H ≥ 1.
struct grid_shape {
  std::uint32_t width = 2;   // W, columns in s
  std::uint32_t height = 1;  // H, rows in t

  std::uint32_t cells() const { return width * height; }
  // Solid angle of one cell: 4π / (W·H).
  float cell_solid_angle() const { return four_pi / float(cells()); }
  friend bool operator==(grid_shape a, grid_shape b) {
    return a.width == b.width && a.height == b.height;
  }
  friend bool operator!=(grid_shape a, grid_shape b) { return !(a == b); }
};

// Index in [0, n) of coordinate x ∈ [0, 1) scaled by n; clamped, NaN → 0.
inline std::uint32_t grid_coordinate_index(float x, std::uint32_t n) {
  const float v = x * float(n);
  if (!(v > 0.0f)) return 0;
  return v < float(n) ? std::uint32_t(v) : n - 1;
}

// Column and row of the cell containing st.
inline glm::uvec2 cell_coordinates(const glm::vec2& st, grid_shape g) {
  return {grid_coordinate_index(st.x, g.width), grid_coordinate_index(st.y, g.height)};
}

// Row-major cell index k = j·W + i of the cell containing st.
inline std::uint32_t cell_of(const glm::vec2& st, grid_shape g) {
  const glm::uvec2 ij = cell_coordinates(st, g);
  return ij.y * g.width + ij.x;
}

inline std::uint32_t cell_of_direction(const glm::vec3& w, grid_shape g) {
  return cell_of(direction_to_st(w), g);
}

// Uniform (s, t) inside cell k from u ∈ [0, 1)²: uniform in solid angle over the cell,
// since dω = 4π ds dt. The result stays inside the cell's half-open box.
inline glm::vec2 sample_cell_st(std::uint32_t k, grid_shape g, const glm::vec2& u) {
  assert(k < g.cells());
  const std::uint32_t i = k % g.width, j = k / g.width;
  float s = (float(i) + u.x) / float(g.width);
  float t = (float(j) + u.y) / float(g.height);
  const float s_hi = float(i + 1) / float(g.width), t_hi = float(j + 1) / float(g.height);
  if (!(s < s_hi)) s = std::nextafter(s_hi, 0.0f);
  if (!(t < t_hi)) t = std::nextafter(t_hi, 0.0f);
  return {s, t};
}

// Density of sample_cell_st in solid angle: 1 / (cell solid angle).
inline float sample_cell_pdf(grid_shape g) { return float(g.cells()) * inv_four_pi; }

}  // namespace smc
