// Directional B-spline grid: the control variate g̃(ω) of one leaf (§4.1; method.md, "B-spline
// grid").
//
// W × H control points c_k (a spectrum each) sit at the cell centres
// ((i + ½)/W, (j + ½)/H) of the (s, t) grid, periodic in s. Two polar values
//   P_0 = mean of row 0 (t = 0),   P_1 = mean of row H-1 (t = 1)
// close the grid at the poles, so g̃ is continuous there and across the φ seam.
//   order 0 (cv1): g̃(ω) = c of the cell containing ω;
//   order 1 (cv2): bilinear interpolation between the knots t = 0, (j + ½)/H …, 1 in t and
//                  the periodic knots (i + ½)/W in s.
// With those polar values both orders integrate to 4π × (mean of all c) exactly, so for the
// isotropic phase function G = ∫ g̃/4π dω = mean(). The sums behind mean() and the polar
// values are kept in double and updated on every write (O(1)); refine() and rebuild_sums()
// recompute them from scratch.
#pragma once

#include "smc/direction.hpp"
#include "smc/spectrum.hpp"

#include <cassert>
#include <cstdint>
#include <vector>

namespace smc {

// Control-variate order of the paper's strategies: cv0 (none), cv1 (order 0), cv2 (order 1).
enum class cv_order { none = 0, constant = 1, linear = 2 };

template <typename Spectrum = glm::vec3>
class bspline_grid {
 public:
  using spectrum = Spectrum;
  using scalar = scalar_of<Spectrum>;
  using wide = wide_of<Spectrum>;
  using traits = spectrum_traits<Spectrum>;

  explicit bspline_grid(grid_shape shape = {}) { reset(shape); }

  // W × H zero coefficients.
  void reset(grid_shape shape) {
    assert(shape.width >= 1 && shape.height >= 1);
    shape_ = shape;
    coeffs_.assign(shape.cells(), traits::zero());
    rebuild_sums();
  }

  grid_shape shape() const { return shape_; }
  std::uint32_t size() const { return shape_.cells(); }
  const Spectrum& coefficient(std::uint32_t k) const {
    assert(k < size());
    return coeffs_[k];
  }

  // Writes c_k, updating the maintained sums in O(1).
  void set(std::uint32_t k, const Spectrum& value) {
    assert(k < size());
    const std::uint32_t row = k / shape_.width;
    for (int c = 0; c < traits::channels; ++c) {
      const double delta = double(traits::get(value, c)) - double(traits::get(coeffs_[k], c));
      add_to(sum_, c, delta);
      if (row == 0) add_to(row_sum_[0], c, delta);
      if (row == shape_.height - 1) add_to(row_sum_[1], c, delta);
    }
    coeffs_[k] = value;
  }

  // Mean of all coefficients = G for the isotropic phase function, O(1) (rounded from the
  // exact double sum; the query snapshot keeps it per leaf).
  Spectrum mean() const { return scaled(sum_, inv_size_); }

  // Polar values P_0 (t = 0) and P_1 (t = 1).
  Spectrum polar_value(int pole) const {
    assert(pole == 0 || pole == 1);
    return scaled(row_sum_[pole], 1.0 / double(shape_.width));
  }

  // g̃ at st for the given order (order none returns 0).
  template <cv_order Order>
  Spectrum evaluate(const glm::vec2& st) const {
    if constexpr (Order == cv_order::linear)
      return evaluate_linear(st);
    else  // below order 1 the polar values are not read
      return evaluate_raw<Order>(coeffs_.data(), shape_, traits::zero(), traits::zero(), st);
  }

  // Order-1 (bilinear) reconstruction.
  Spectrum evaluate_linear(const glm::vec2& st) const {
    return bilinear_at(coeffs_.data(), shape_, polar_value(0), polar_value(1), st);
  }

  // g̃ of order `Order` from raw grid data (coefficients, shape, polar values): the one
  // implementation behind evaluate() and the query snapshot (snapshot.hpp).
  template <cv_order Order>
  static Spectrum evaluate_raw(const Spectrum* coeffs, grid_shape shape, const Spectrum& p0,
                               const Spectrum& p1, const glm::vec2& st) {
    if constexpr (Order == cv_order::none) {
      return traits::zero();
    } else if constexpr (Order == cv_order::constant) {
      return coeffs[cell_of(st, shape)];
    } else {
      return bilinear_at(coeffs, shape, p0, p1, st);
    }
  }

  static Spectrum bilinear_at(const Spectrum* coeffs, grid_shape shape, const Spectrum& p0,
                              const Spectrum& p1, const glm::vec2& st) {
    const std::uint32_t W = shape.width, H = shape.height;
    // s: periodic knots at (i + ½)/W; u ∈ [-½, W - ½).
    const float u = clamp01(st.x) * float(W) - 0.5f;
    std::uint32_t i0 = W - 1;
    float fu = u + 1.0f;  // u < 0: between the last knot (wrapped) and knot 0
    if (u >= 0.0f) {
      i0 = std::uint32_t(u);
      i0 = i0 < W ? i0 : W - 1;
      fu = u - float(i0);
    }
    const std::uint32_t i1 = i0 + 1 == W ? 0 : i0 + 1;
    fu = clamp01(fu);
    auto row_lerp = [&](std::uint32_t row) {
      const Spectrum* r = coeffs + std::size_t(row) * W;
      return lerp(r[i0], r[i1], fu);
    };
    // t: knots 0 (P_0), (j + ½)/H, 1 (P_1).
    const float th = clamp01(st.y) * float(H);
    if (th < 0.5f)  // between P_0 and row 0: weight 0 at the pole, 1 at the knot
      return lerp(p0, row_lerp(0), 2.0f * th);
    if (th > float(H) - 0.5f)  // between row H-1 and P_1
      return lerp(row_lerp(H - 1), p1, clamp01(2.0f * (th - (float(H) - 0.5f))));
    if (H == 1) return row_lerp(0);
    const float v = th - 0.5f;  // ∈ [0, H - 1]
    std::uint32_t j0 = std::uint32_t(v);
    j0 = j0 < H - 1 ? j0 : H - 2;
    return lerp(row_lerp(j0), row_lerp(j0 + 1), clamp01(v - float(j0)));
  }

  // 2W × 2H, each coefficient copied into its four sub-cells: mean() is unchanged.
  void refine() {
    const grid_shape old = shape_;
    const grid_shape fine{2 * old.width, 2 * old.height};
    std::vector<Spectrum> next(fine.cells());
    for (std::uint32_t j = 0; j < fine.height; ++j)
      for (std::uint32_t i = 0; i < fine.width; ++i)
        next[j * fine.width + i] = coeffs_[(j / 2) * old.width + i / 2];
    coeffs_.swap(next);
    shape_ = fine;
    rebuild_sums();
  }

  // Recomputes the maintained sums from the coefficients, O(N).
  void rebuild_sums() {
    inv_size_ = 1.0 / double(size());
    zero_wide(sum_);
    zero_wide(row_sum_[0]);
    zero_wide(row_sum_[1]);
    for (std::uint32_t k = 0; k < size(); ++k) {
      const std::uint32_t row = k / shape_.width;
      for (int c = 0; c < traits::channels; ++c) {
        const double v = double(traits::get(coeffs_[k], c));
        add_to(sum_, c, v);
        if (row == 0) add_to(row_sum_[0], c, v);
        if (row == shape_.height - 1) add_to(row_sum_[1], c, v);
      }
    }
  }

  std::size_t bytes() const { return coeffs_.capacity() * sizeof(Spectrum); }
  const Spectrum* data() const { return coeffs_.data(); }

 private:
  using wide_traits = spectrum_traits<wide>;

  static float clamp01(float x) { return x > 0.0f ? (x < 1.0f ? x : 1.0f) : 0.0f; }
  static void zero_wide(wide& w) {
    for (int c = 0; c < traits::channels; ++c) wide_traits::set(w, c, 0.0);
  }
  static void add_to(wide& w, int c, double v) {
    wide_traits::set(w, c, wide_traits::get(w, c) + v);
  }
  static Spectrum scaled(const wide& w, double f) {
    Spectrum s = traits::zero();
    for (int c = 0; c < traits::channels; ++c)
      traits::set(s, c, scalar(wide_traits::get(w, c) * f));
    return s;
  }
  // a·(1 - f) + b·f: a convex combination, so huge finite inputs cannot overflow.
  static Spectrum lerp(const Spectrum& a, const Spectrum& b, float f) {
    return a * scalar(1.0f - f) + b * scalar(f);
  }

  grid_shape shape_{};
  std::vector<Spectrum> coeffs_;
  wide sum_{};
  wide row_sum_[2]{};
  double inv_size_ = 1.0;
};

}  // namespace smc
