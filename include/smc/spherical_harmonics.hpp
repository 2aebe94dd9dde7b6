// Real spherical harmonics of degree ≤ 3 and a leaf's radiance projected onto them: what the
// harmonic form of the vertex distribution convolves with a zonal lobe in O(1) (Funk-Hecke;
// docs/method.md, "Anisotropy: the harmonic control variate").
//
//   Y_lm : the orthonormal real basis, l ≤ 3 (16 functions), on unit vectors;
//   Σ_m Y_lm(a)·Y_lm(b) = (2l+1)/4π · P_l(a·b)   (addition theorem);
//   a lobe Φ(ω) = φ(d·ω) around an axis d, with Legendre moments a_l = 2π ∫ φ(μ) P_l(μ) dμ,
//   gives ∫ Y_lm(ω)·Φ(ω) dω = a_l·Y_lm(d)   (Funk-Hecke).
// A leaf's projection P_lm = ∫ c(ω)·Y_lm(ω) dω of its cell-constant radiance c (c_k in cell k)
// is Σ_k c_k·I_k,lm with I_k,lm = ∫_cell k Y_lm, tabulated per grid shape by Gauss-Legendre
// quadrature in (θ, φ), where the integrands are trigonometric polynomials of degree ≤ 4
// (accurate to float rounding on every shape).
#pragma once

#include "smc/direction.hpp"
#include "smc/spectrum.hpp"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <utility>
#include <vector>

namespace smc {

inline constexpr int sh_degree = 3;
inline constexpr int sh_terms = (sh_degree + 1) * (sh_degree + 1);

// Y_lm(w) for l ≤ 3 in the order (l, m = -l … l) → index l² + l + m; w unit.
template <typename T>
void sh_basis(T x, T y, T z, T* out) {
  out[0] = T(0.28209479177387814);
  out[1] = T(0.4886025119029199) * y;
  out[2] = T(0.4886025119029199) * z;
  out[3] = T(0.4886025119029199) * x;
  out[4] = T(1.0925484305920792) * x * y;
  out[5] = T(1.0925484305920792) * y * z;
  out[6] = T(0.31539156525252005) * (T(3) * z * z - T(1));
  out[7] = T(1.0925484305920792) * x * z;
  out[8] = T(0.5462742152960396) * (x * x - y * y);
  out[9] = T(0.5900435899266435) * y * (T(3) * x * x - y * y);
  out[10] = T(2.890611442640554) * x * y * z;
  out[11] = T(0.4570457994644658) * y * (T(5) * z * z - T(1));
  out[12] = T(0.3731763325901154) * z * (T(5) * z * z - T(3));
  out[13] = T(0.4570457994644658) * x * (T(5) * z * z - T(1));
  out[14] = T(1.445305721320277) * z * (x * x - y * y);
  out[15] = T(0.5900435899266435) * x * (x * x - T(3) * y * y);
}
inline void sh_basis(const glm::vec3& w, float* out) { sh_basis(w.x, w.y, w.z, out); }

// The degree of the term at index i (0 … 15).
inline constexpr int sh_band(int i) { return i < 1 ? 0 : (i < 4 ? 1 : (i < 9 ? 2 : 3)); }

// Σ_k c_k·Y_lm(ω) at ω: the projected radiance L_SH(ω) from its 16 coefficients.
template <typename Spectrum>
Spectrum sh_evaluate(const Spectrum* coefficients, const float* y) {
  Spectrum sum = scale(coefficients[0], y[0]);
  for (int i = 1; i < sh_terms; ++i) sum = sum + scale(coefficients[i], y[i]);
  return sum;
}

// ∫ over cell k of Y_lm, for every cell of one shape: row k holds the 16 values.
class sh_cell_integrals {
 public:
  explicit sh_cell_integrals(grid_shape g) : shape_(g), value_(std::size_t(g.cells()) * sh_terms) {
    // Gauss-Legendre, 12 points: exact to double rounding for these integrands on [0, π]
    static constexpr int n = 12;
    static constexpr double x[n / 2] = {0.1252334085114689, 0.3678314989981802, 0.5873179542866175,
                                        0.7699026741943047, 0.9041172563704749, 0.9815606342467192};
    static constexpr double wgt[n / 2] = {0.2491470458134028, 0.2334925365383548,
                                          0.2031674267230659, 0.1600783285433462,
                                          0.1069393259953184, 0.0471753363865118};
    const double pi_d = 3.14159265358979323846;
    double node[n], weight[n];
    for (int i = 0; i < n / 2; ++i) {
      node[i] = -x[i];
      node[n - 1 - i] = x[i];
      weight[i] = weight[n - 1 - i] = wgt[i];
    }
    for (std::uint32_t j = 0; j < g.height; ++j) {
      // t = (1 - cos θ)/2: the row's θ interval
      const double th0 = std::acos(1.0 - 2.0 * double(j) / double(g.height));
      const double th1 = std::acos(1.0 - 2.0 * double(j + 1) / double(g.height));
      for (std::uint32_t i = 0; i < g.width; ++i) {
        const double ph0 = 2.0 * pi_d * double(i) / double(g.width);
        const double ph1 = 2.0 * pi_d * double(i + 1) / double(g.width);
        double sum[sh_terms] = {};
        for (int a = 0; a < n; ++a) {
          const double th = 0.5 * (th0 + th1) + 0.5 * (th1 - th0) * node[a];
          const double st = std::sin(th), ct = std::cos(th);
          for (int b = 0; b < n; ++b) {
            const double ph = 0.5 * (ph0 + ph1) + 0.5 * (ph1 - ph0) * node[b];
            double y[sh_terms];
            sh_basis(st * std::cos(ph), st * std::sin(ph), ct, y);
            const double w = weight[a] * weight[b] * st;
            for (int l = 0; l < sh_terms; ++l) sum[l] += w * y[l];
          }
        }
        const double jac = 0.25 * (th1 - th0) * (ph1 - ph0);
        float* row = &value_[(std::size_t(j) * g.width + i) * sh_terms];
        for (int l = 0; l < sh_terms; ++l) row[l] = float(sum[l] * jac);
      }
    }
  }
  grid_shape shape() const { return shape_; }
  std::size_t bytes() const { return value_.capacity() * sizeof(float); }
  const float* cell(std::uint32_t k) const { return &value_[std::size_t(k) * sh_terms]; }

  // P_lm = Σ_k c_k·I_k,lm for the cell coefficients c (shape().cells() of them), in float (an
  // approximation of the radiance whatever its rounding: the harmonic form's integral is exact
  // for any coefficients, docs/method.md, "Anisotropy: the harmonic control variate").
  template <typename Spectrum>
  void project(const Spectrum* c, Spectrum* out) const {
    using traits = spectrum_traits<Spectrum>;
    constexpr int C = traits::channels;
    float sum[C][sh_terms] = {};
    for (std::uint32_t k = 0; k < shape_.cells(); ++k) {
      const float* I = cell(k);
      for (int ch = 0; ch < C; ++ch) {
        const float v = float(traits::get(c[k], ch));
        for (int l = 0; l < sh_terms; ++l) sum[ch][l] += v * I[l];
      }
    }
    for (int l = 0; l < sh_terms; ++l) {
      out[l] = traits::zero();
      for (int ch = 0; ch < C; ++ch) traits::set(out[l], ch, scalar_of<Spectrum>(sum[ch][l]));
    }
  }

 private:
  grid_shape shape_;
  std::vector<float> value_;
};

// The tables of the shapes met so far (built on first use; not thread-safe: the cache's
// writer owns it, the snapshot rebuild uses it).
class sh_cell_integral_set {
 public:
  // Shapes of more cells keep no projection (their leaves use the cache form).
  static constexpr std::uint32_t max_cells = 8192;
  const sh_cell_integrals* find(grid_shape g) {
    if (g.cells() == 0 || g.cells() > max_cells) return nullptr;
    const auto key = std::make_pair(g.width, g.height);
    auto it = tables_.find(key);
    if (it == tables_.end()) it = tables_.emplace(key, sh_cell_integrals(g)).first;
    return &it->second;
  }
  // Bytes find(g) would add: none if g is tabulated already or not tabulated at all.
  std::size_t bytes_to_add(grid_shape g) const {
    if (g.cells() == 0 || g.cells() > max_cells) return 0;
    return tables_.count(std::make_pair(g.width, g.height))
               ? 0
               : std::size_t(g.cells()) * sh_terms * sizeof(float);
  }
  // Bytes of the tables (their values).
  std::size_t bytes() const {
    std::size_t b = 0;
    for (const auto& t : tables_) b += t.second.bytes();
    return b;
  }

 private:
  std::map<std::pair<std::uint32_t, std::uint32_t>, sh_cell_integrals> tables_;
};

}  // namespace smc
