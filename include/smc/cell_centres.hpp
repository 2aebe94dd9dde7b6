// The centre directions ω_k of a leaf grid's cells (the (s, t) centre of cell k mapped to the
// sphere), tabulated once per power-of-two shape: the product form of vertex_distribution.hpp
// sums over them, G = (4π/N)·Σ_k c_k·Φ(ω_o, ω_k), exact for the cell-constant control variate
// because the (s, t) map is equal-area (every cell has solid angle 4π/N).
#pragma once

#include "smc/direction.hpp"

#include <cstdint>
#include <vector>

namespace smc {

// The centre directions of the cells of every power-of-two grid shape of at most max_cells
// cells (one table per estimator, built once: lookups are lock-free).
class cell_centre_table {
 public:
  static constexpr int max_log = 12;  // up to 4096 cells

  explicit cell_centre_table(std::uint32_t max_cells) {
    while (log_cells_ < max_log && (std::uint32_t(2) << log_cells_) <= max_cells) ++log_cells_;
    if (max_cells == 0) log_cells_ = -1;
    for (int a = 0; a <= max_log; ++a)
      for (int b = 0; b <= max_log; ++b) offset_[a][b] = npos;
    for (int a = 0; a <= log_cells_; ++a)
      for (int b = 0; a + b <= log_cells_; ++b) {
        offset_[a][b] = std::uint32_t(dirs_.size());
        const grid_shape g{std::uint32_t(1) << a, std::uint32_t(1) << b};
        for (std::uint32_t k = 0; k < g.cells(); ++k)
          dirs_.push_back(st_to_direction(sample_cell_st(k, g, {0.5f, 0.5f})));
      }
  }
  // The shape's centres (index k = cell k), or nullptr if it is not tabulated.
  const glm::vec3* find(grid_shape g) const {
    const int a = log2_exact(g.width), b = log2_exact(g.height);
    if (a < 0 || b < 0 || a > max_log || b > max_log || offset_[a][b] == npos) return nullptr;
    return dirs_.data() + offset_[a][b];
  }

 private:
  static constexpr std::uint32_t npos = ~std::uint32_t(0);
  static int log2_exact(std::uint32_t v) {
    if (v == 0 || (v & (v - 1)) != 0) return -1;
    int l = 0;
    while ((std::uint32_t(1) << l) != v) ++l;
    return l;
  }
  int log_cells_ = 0;
  std::uint32_t offset_[max_log + 1][max_log + 1];
  std::vector<glm::vec3> dirs_;
};

}  // namespace smc
