// Phase functions (§3.2, eq. 5) in the conventions of method.md, "Anisotropy": Φ(ω_o, ω_i) with ω_o
// pointing back toward the previous vertex (toward the camera) and ω_i the trace direction.
// Both are normalised over ω_i. Each has eval, sample(ω_o, u) → (ω_i, pdf) and pdf, with
// pdf == eval (perfect importance sampling). Any type with these three members can be passed
// to the estimators; one that also has moments(ω_o) (a zonal lobe: its axis and Legendre
// moments) gets the harmonic control variate (docs/embedding.md, "Phase functions").
#pragma once

#include "smc/direction.hpp"

#include <glm/geometric.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <type_traits>
#include <utility>
#include <vector>

namespace smc {

struct phase_sample {
  glm::vec3 direction;  // ω_i, unit
  float pdf;            // solid-angle density, = Φ(ω_o, ω_i)
};

// A zonal lobe Φ(ω_o, ω) = φ(axis·ω): its axis (unit) and Legendre moments
// a_l = 2π ∫ φ(μ)·P_l(μ) dμ for l ≤ 3 (a_0 = 1 for a normalised lobe), which is all the harmonic
// control variate needs of it (Funk-Hecke: ∫ Y_lm·Φ = a_l·Y_lm(axis)).
struct zonal_moments {
  glm::vec3 axis;
  float a[4];
};

// True for a lobe type with `zonal_moments moments(const glm::vec3& wo) const`.
template <typename Lobe, typename = void>
struct has_zonal_moments : std::false_type {};
template <typename Lobe>
struct has_zonal_moments<Lobe, std::void_t<decltype(std::declval<const Lobe&>().moments(
                                   std::declval<const glm::vec3&>()))>> : std::true_type {};
template <typename Lobe>
inline constexpr bool has_zonal_moments_v = has_zonal_moments<Lobe>::value;

// An orthonormal basis around a unit z (Duff et al. 2017, "Building an orthonormal basis,
// revisited"): branch-free apart from the sign, no NaN anywhere on the sphere.
inline void orthonormal_basis(const glm::vec3& z, glm::vec3& x, glm::vec3& y) {
  const float sign = std::copysign(1.0f, z.z);
  const float a = -1.0f / (sign + z.z);
  const float b = z.x * z.y * a;
  x = {1.0f + sign * z.x * z.x * a, sign * b, -sign * z.x};
  y = {b, sign + z.y * z.y * a, -z.y};
}

// The unit direction at cosine c from a unit axis, at azimuth 2π·u around it.
inline glm::vec3 direction_around(const glm::vec3& axis, float c, float u) {
  c = c < -1.0f ? -1.0f : (c > 1.0f ? 1.0f : c);
  const float sin2 = 1.0f - c * c;
  const float sin_theta = std::sqrt(sin2 > 0.0f ? sin2 : 0.0f);
  const float phi = two_pi * u;
  glm::vec3 x, y;
  orthonormal_basis(axis, x, y);
  return glm::normalize(sin_theta * std::cos(phi) * x + sin_theta * std::sin(phi) * y + c * axis);
}

// Uniform on the sphere from u ∈ [0, 1)², density 1/4π.
inline glm::vec3 sample_uniform_sphere(const glm::vec2& u) {
  return st_to_direction(u);  // (s, t) is an equal-area map: uniform (s, t) is uniform ω
}
inline float uniform_sphere_pdf() { return inv_four_pi; }

struct isotropic_phase {
  zonal_moments moments(const glm::vec3& wo) const { return {-wo, {1.0f, 0.0f, 0.0f, 0.0f}}; }
  float eval(const glm::vec3&, const glm::vec3&) const { return inv_four_pi; }
  float pdf(const glm::vec3&, const glm::vec3&) const { return inv_four_pi; }
  phase_sample sample(const glm::vec3&, const glm::vec2& u) const {
    return {sample_uniform_sphere(u), inv_four_pi};
  }
};

// A diffuse surface's cosine lobe around its unit normal n, as a directional density of the
// same shape: Φ(ω_o, ω_i) = max(0, n·ω_i)/π, normalised over the sphere (0 below the surface).
// A renderer passes it where the estimators take a phase function, so that a surface vertex
// draws from the cache's mixture (1 - ε)·p_cache + ε·p_cosine (method.md, "Surfaces"); the
// reflected radiance is then ρ·L·Φ/p. Sampling is Malley's method (cosine-weighted).
struct cosine_lobe {
  glm::vec3 n{0.0f, 0.0f, 1.0f};
  // 2∫_0^1 μ·P_l(μ) dμ: 1, 2/3, 1/4, 0
  zonal_moments moments(const glm::vec3&) const { return {n, {1.0f, 2.0f / 3.0f, 0.25f, 0.0f}}; }
  float eval(const glm::vec3&, const glm::vec3& wi) const {
    const float c = glm::dot(n, wi);
    return c > 0.0f ? c * inv_pi : 0.0f;
  }
  float pdf(const glm::vec3& wo, const glm::vec3& wi) const { return eval(wo, wi); }
  phase_sample sample(const glm::vec3& wo, const glm::vec2& u) const {
    const float r = std::sqrt(u.x), phi = two_pi * u.y;
    const float z = std::sqrt(1.0f - u.x > 0.0f ? 1.0f - u.x : 0.0f);
    glm::vec3 x, y;
    orthonormal_basis(n, x, y);
    const glm::vec3 wi = glm::normalize(r * std::cos(phi) * x + r * std::sin(phi) * y + z * n);
    return {wi, eval(wo, wi)};  // the density at the returned (rounded) direction
  }
};

// Henyey-Greenstein: Φ = (1 - g²) / (4π (1 + g² + 2g cos θ)^{3/2}) with cos θ = ω_o·ω_i, so
// g > 0 scatters forward (ω_i ≈ -ω_o, the incoming ray's travel direction). E[-ω_o·ω_i] = g.
// g is clamped to [-0.999, 0.999] (as pbrt-v4 clamps to ±0.99): at |g| → 1 the density
// becomes a delta and float arithmetic loses it; below that bound no NaN or Inf arises.
// |g| < 1e-3 is taken as 0 (isotropic), where the inverse CDF loses its precision: sampling
// and density then agree exactly.
class henyey_greenstein {
 public:
  static constexpr float max_g = 0.999f;

  explicit henyey_greenstein(float g) : g_(g > max_g ? max_g : (g < -max_g ? -max_g : g)) {
    if (!(g == g) || std::abs(g_) < 1e-3f) g_ = 0.0f;  // NaN or tiny: isotropic
  }
  float g() const { return g_; }
  // about the travel direction -ω_o, a_l = g^l
  zonal_moments moments(const glm::vec3& wo) const {
    return {-wo, {1.0f, g_, g_ * g_, g_ * g_ * g_}};
  }

  // Density as a function of cos θ = ω_o·ω_i.
  float eval_cos(float cos_theta) const {
    const float denom = 1.0f + g_ * g_ + 2.0f * g_ * cos_theta;
    const float d = denom > 1e-12f ? denom : 1e-12f;
    return inv_four_pi * (1.0f - g_ * g_) / (d * std::sqrt(d));
  }
  float eval(const glm::vec3& wo, const glm::vec3& wi) const { return eval_cos(glm::dot(wo, wi)); }
  float pdf(const glm::vec3& wo, const glm::vec3& wi) const { return eval(wo, wi); }

  // Inverts the CDF of cos θ; u.y sets the azimuth around ω_o.
  phase_sample sample(const glm::vec3& wo, const glm::vec2& u) const {
    float cos_theta;
    if (std::abs(g_) < 1e-3f) {
      cos_theta = 1.0f - 2.0f * u.x;
    } else {
      const float sq = (1.0f - g_ * g_) / (1.0f + g_ - 2.0f * g_ * u.x);
      cos_theta = -(1.0f + g_ * g_ - sq * sq) / (2.0f * g_);
    }
    const glm::vec3 wi = direction_around(wo, cos_theta, u.y);
    // the density at the returned (rounded) direction, so that pdf == eval exactly there
    return {wi, eval(wo, wi)};
  }

 private:
  float g_;
};

// A two-term Henyey-Greenstein mixture w·HG(g1) + (1 - w)·HG(g2) (e.g. a forward and a back
// lobe, as for clouds and haze). w is clamped into [0, 1] (NaN: 1).
class double_henyey_greenstein {
 public:
  double_henyey_greenstein(float g1, float g2, float w)
      : a_(g1), b_(g2), w_(w >= 0.0f ? (w <= 1.0f ? w : 1.0f) : (w == w ? 0.0f : 1.0f)) {}
  float weight() const { return w_; }
  const henyey_greenstein& first() const { return a_; }
  const henyey_greenstein& second() const { return b_; }

  zonal_moments moments(const glm::vec3& wo) const {
    const zonal_moments p = a_.moments(wo), q = b_.moments(wo);
    zonal_moments m{p.axis, {}};
    for (int l = 0; l < 4; ++l) m.a[l] = w_ * p.a[l] + (1.0f - w_) * q.a[l];
    return m;
  }
  float eval(const glm::vec3& wo, const glm::vec3& wi) const {
    const float c = glm::dot(wo, wi);
    return w_ * a_.eval_cos(c) + (1.0f - w_) * b_.eval_cos(c);
  }
  float pdf(const glm::vec3& wo, const glm::vec3& wi) const { return eval(wo, wi); }
  // u.x chooses the term and is reused (rescaled) for its cosine.
  phase_sample sample(const glm::vec3& wo, const glm::vec2& u) const {
    const bool first = u.x < w_;
    const float v = first ? u.x / w_ : (u.x - w_) / (1.0f - w_);
    const float x = v < one_minus_epsilon ? (v > 0.0f ? v : 0.0f) : one_minus_epsilon;
    const glm::vec3 wi = (first ? a_ : b_).sample(wo, {x, u.y}).direction;
    return {wi, eval(wo, wi)};
  }

 private:
  henyey_greenstein a_, b_;
  float w_;
};

// A phase function given as a table of φ(μ) at M + 1 evenly spaced μ = cos(angle to the travel
// direction -ω_o) from -1 to 1, linear in between (measured or Mie-computed data). The table is
// normalised at construction (2π ∫ φ dμ = 1); sampling inverts the piecewise-quadratic CDF
// exactly. Throws std::invalid_argument for fewer than 2 values or a negative, non-finite or
// all-zero table.
class tabulated_phase {
 public:
  explicit tabulated_phase(std::vector<float> values) : f_(std::move(values)) {
    if (f_.size() < 2)
      throw std::invalid_argument("smc::tabulated_phase: at least two values are needed");
    for (float v : f_)
      if (!(v >= 0.0f) || !std::isfinite(v))
        throw std::invalid_argument("smc::tabulated_phase: a value is negative or not finite");
    const std::size_t M = f_.size() - 1;
    h_ = 2.0 / double(M);
    double total = 0.0;
    for (std::size_t i = 0; i < M; ++i) total += 0.5 * h_ * (double(f_[i]) + double(f_[i + 1]));
    total *= 2.0 * 3.14159265358979323846;
    if (!(total > 0.0) || !std::isfinite(total))
      throw std::invalid_argument("smc::tabulated_phase: the table integrates to zero");
    for (float& v : f_) v = float(double(v) / total);
    cdf_.assign(M + 1, 0.0);
    for (std::size_t i = 0; i < M; ++i)
      cdf_[i + 1] = cdf_[i] + 0.5 * h_ * (double(f_[i]) + double(f_[i + 1]));
    // Legendre moments of the interpolant: 3-point Gauss-Legendre per piece is exact (degree 4)
    const double x3[3] = {-0.7745966692414834, 0.0, 0.7745966692414834};
    const double w3[3] = {5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0};
    double a[4] = {};
    for (std::size_t i = 0; i < M; ++i)
      for (int q = 0; q < 3; ++q) {
        const double s = 0.5 * (1.0 + x3[q]), mu = -1.0 + h_ * (double(i) + s);
        const double phi = double(f_[i]) + (double(f_[i + 1]) - double(f_[i])) * s;
        const double P[4] = {1.0, mu, 0.5 * (3.0 * mu * mu - 1.0),
                             0.5 * mu * (5.0 * mu * mu - 3.0)};
        for (int l = 0; l < 4; ++l) a[l] += 0.5 * h_ * w3[q] * phi * P[l];
      }
    for (int l = 0; l < 4; ++l) a_[l] = float(2.0 * 3.14159265358979323846 * a[l]);
  }

  zonal_moments moments(const glm::vec3& wo) const { return {-wo, {a_[0], a_[1], a_[2], a_[3]}}; }
  // φ at μ, linear between the table's points.
  float eval_mu(float mu) const {
    const std::size_t M = f_.size() - 1;
    const float x = (mu + 1.0f) / float(h_);
    const std::size_t i = x > 0.0f ? std::min(std::size_t(x), M - 1) : 0;
    const float s = std::min(std::max(x - float(i), 0.0f), 1.0f);
    return f_[i] + (f_[i + 1] - f_[i]) * s;
  }
  float eval(const glm::vec3& wo, const glm::vec3& wi) const { return eval_mu(-glm::dot(wo, wi)); }
  float pdf(const glm::vec3& wo, const glm::vec3& wi) const { return eval(wo, wi); }
  // u.x picks μ through the CDF (a piece, then the quadratic inside it), u.y the azimuth.
  phase_sample sample(const glm::vec3& wo, const glm::vec2& u) const {
    const std::size_t M = f_.size() - 1;
    const double target = double(u.x) * cdf_[M];
    std::size_t i = std::size_t(std::upper_bound(cdf_.begin(), cdf_.end(), target) - cdf_.begin());
    i = i > 0 ? std::min(i - 1, M - 1) : 0;  // cdf_i ≤ target < cdf_{i+1}: a piece of mass
    const double f0 = f_[i], f1 = f_[i + 1];
    // inside the piece: ∫_0^s (f0 + (f1 - f0)σ) dσ·h = target - cdf_i
    const double U = std::max(0.0, (target - cdf_[i]) / h_);
    const double root = std::sqrt(std::max(0.0, f0 * f0 + 2.0 * (f1 - f0) * U));
    const double denom = f0 + root;
    double s = denom > 0.0 ? 2.0 * U / denom : 0.5;
    s = std::min(std::max(s, 0.0), 1.0);
    const float mu = float(-1.0 + h_ * (double(i) + s));
    const glm::vec3 wi = direction_around(-wo, mu, u.y);
    return {wi, eval(wo, wi)};
  }

 private:
  std::vector<float> f_;     // normalised φ at μ_i = -1 + i·h
  std::vector<double> cdf_;  // ∫_{-1}^{μ_i} φ dμ
  double h_ = 2.0;
  float a_[4] = {1.0f, 0.0f, 0.0f, 0.0f};
};

}  // namespace smc
