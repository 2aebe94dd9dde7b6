// Phase functions (§3.2, eq. 5) in the conventions of method.md, "Anisotropy": Φ(ω_o, ω_i) with ω_o
// pointing back toward the previous vertex (toward the camera) and ω_i the trace direction.
// Both are normalised over ω_i. Each has eval, sample(ω_o, u) → (ω_i, pdf) and pdf, with
// pdf == eval (perfect importance sampling). Any type with these three members can be passed
// to the estimators.
#pragma once

#include "smc/direction.hpp"

#include <glm/geometric.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include <cmath>

namespace smc {

struct phase_sample {
  glm::vec3 direction;  // ω_i, unit
  float pdf;            // solid-angle density, = Φ(ω_o, ω_i)
};

// An orthonormal basis around a unit z (Duff et al. 2017, "Building an orthonormal basis,
// revisited"): branch-free apart from the sign, no NaN anywhere on the sphere.
inline void orthonormal_basis(const glm::vec3& z, glm::vec3& x, glm::vec3& y) {
  const float sign = std::copysign(1.0f, z.z);
  const float a = -1.0f / (sign + z.z);
  const float b = z.x * z.y * a;
  x = {1.0f + sign * z.x * z.x * a, sign * b, -sign * z.x};
  y = {b, sign + z.y * z.y * a, -z.y};
}

// Uniform on the sphere from u ∈ [0, 1)², density 1/4π.
inline glm::vec3 sample_uniform_sphere(const glm::vec2& u) {
  return st_to_direction(u);  // (s, t) is an equal-area map: uniform (s, t) is uniform ω
}
inline float uniform_sphere_pdf() { return inv_four_pi; }

struct isotropic_phase {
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
    cos_theta = cos_theta < -1.0f ? -1.0f : (cos_theta > 1.0f ? 1.0f : cos_theta);
    const float sin2 = 1.0f - cos_theta * cos_theta;
    const float sin_theta = std::sqrt(sin2 > 0.0f ? sin2 : 0.0f);
    const float phi = two_pi * u.y;
    glm::vec3 x, y;
    orthonormal_basis(wo, x, y);
    const glm::vec3 wi = glm::normalize(sin_theta * std::cos(phi) * x +
                                        sin_theta * std::sin(phi) * y + cos_theta * wo);
    // the density at the returned (rounded) direction, so that pdf == eval exactly there
    return {wi, eval(wo, wi)};
  }

 private:
  float g_;
};

}  // namespace smc
