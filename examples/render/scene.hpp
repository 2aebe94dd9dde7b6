// A scene of the reference renderer (docs/scenes.md): a box of medium (σ_t homogeneous, or
// scaled voxel densities: medium.hpp; albedo α; isotropic or Henyey-Greenstein), optional
// surfaces and emitters (geometry.hpp), an optional directional light, a gradient background
// at infinity and a pinhole camera. The default-constructed world is the
// `testbed` (the paper's §5 test-bed, made exact): the box [-1, 1]^3, σ_t = 3, albedo α, lit by
// the gradient background, seen from (0, 0, 4) down -z with a 40° vertical FOV, no surfaces.
// Thin coloured panes (geometry.hpp, material::transmittance) are crossed, not hit: rays and
// shadow rays pass them, multiplied by their transmittance.
// Built-in scenes and the JSON scene files are made by scene_file.hpp.
#pragma once

#include "geometry.hpp"
#include "participating_medium.hpp"
#include "ray.hpp"

#include <smc/direction.hpp>
#include <smc/octree.hpp>
#include <smc/phase.hpp>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <cmath>
#include <limits>
#include <memory>
#include <string>

namespace render {

// Where the camera is and where it looks (a pinhole, vertical field of view in degrees).
struct view {
  glm::vec3 eye{0.0f, 0.0f, 4.0f};
  glm::vec3 look_at{0.0f, 0.0f, 0.0f};
  glm::vec3 up{0.0f, 1.0f, 0.0f};
  float fov_degrees = 40.0f;
};

// The medium's phase function: Henyey-Greenstein of asymmetry g, exactly the isotropic phase
// (and its sampling) at g = 0.
struct medium_phase {
  smc::henyey_greenstein hg{0.0f};
  bool isotropic = true;
  medium_phase() = default;
  explicit medium_phase(float g) : hg(g), isotropic(hg.g() == 0.0f) {}
  float eval(const glm::vec3& wo, const glm::vec3& wi) const {
    return isotropic ? smc::inv_four_pi : hg.eval(wo, wi);
  }
  float pdf(const glm::vec3& wo, const glm::vec3& wi) const { return eval(wo, wi); }
  smc::phase_sample sample(const glm::vec3& wo, const glm::vec2& u) const {
    return isotropic ? smc::isotropic_phase{}.sample(wo, u) : hg.sample(wo, u);
  }
  // the zonal form the harmonic control variate needs (smc::zonal_moments)
  smc::zonal_moments moments(const glm::vec3& wo) const { return hg.moments(wo); }
};

// A directional light (the sun) reached only by next-event estimation: radiance `radiance`
// (the irradiance on a plane facing it) from the unit direction `direction` (toward the light).
struct directional_light {
  glm::vec3 direction{0.0f, 1.0f, 0.0f};
  glm::vec3 radiance{0.0f};
};

struct world {
  std::string name = "testbed";
  float sigma_t = 3.0f;  // with a density grid: the scale of its values
  float albedo = 0.8f;
  float anisotropy = 0.0f;  // the Henyey-Greenstein g of the medium (0: isotropic)
  smc::aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  std::shared_ptr<const voxel_medium> density;  // null: homogeneous σ_t in the box
  // The medium as the transports query it (valid while density is not replaced).
  participating_medium medium() const { return {sigma_t, density.get()}; }
  glm::vec3 top{1.0f, 0.85f, 0.6f};
  glm::vec3 bottom{0.1f, 0.25f, 0.6f};
  directional_light sun;  // off while its radiance is 0
  view camera;
  std::shared_ptr<const geometry> surfaces;  // null: the medium alone

  // The testbed with a constant background c (the energy-conservation check: at α = 1 every
  // pixel is c).
  static world constant_background(float albedo, glm::vec3 c) {
    world s;
    s.albedo = albedo;
    s.top = s.bottom = c;
    return s;
  }

  // `halfspace` (docs/scenes.md; the deep-media check): a semi-infinite homogeneous medium,
  // σ_t = 1, below z = 0 under a constant sky of radiance 1, seen from 5 above the surface at
  // exit cosine mu (1: straight down) with a 1° FOV. Isotropic, its exit radiance is
  // Chandrasekhar's closed form (chandrasekhar.hpp). The box stands in for the half-space:
  // fit_halfspace() sizes it for the albedo.
  static world halfspace(float albedo, float mu = 1.0f) {
    world s;
    s.name = "halfspace";
    s.sigma_t = 1.0f;
    s.albedo = albedo;
    s.top = s.bottom = glm::vec3(1.0f);
    const float sin_t = std::sqrt(std::fmax(0.0f, 1.0f - mu * mu));
    s.camera.eye = 5.0f * glm::vec3(0.0f, -sin_t, mu);
    s.camera.fov_degrees = 1.0f;
    s.fit_halfspace();
    return s;
  }
  // The half-space's box for its albedo and g: 30 mean free paths plus 20 diffusion lengths
  // 1/√(3(1 - α)(1 - g)) deep (at most 4000), twice as wide, so that light entering through
  // the box's other faces reaches the view attenuated by e^{-20} or less.
  void fit_halfspace() {
    const float diffusion =
        1.0f / std::sqrt(3.0f * std::fmax((1.0f - albedo) * (1.0f - anisotropy), 1e-6f));
    const float depth = std::fmin(30.0f + 20.0f * diffusion, 4000.0f) / sigma_t;
    box = {glm::vec3(-depth, -depth, -depth), glm::vec3(depth, depth, 0.0f)};
  }

  bool has_surfaces() const { return surfaces && !surfaces->empty(); }
  bool has_sun() const {
    return sun.radiance.x > 0.0f || sun.radiance.y > 0.0f || sun.radiance.z > 0.0f;
  }

  // L_b(ω) = bottom + (top - bottom)·(ω_y + 1)/2, ω the escaping ray's travel direction.
  glm::vec3 background(const glm::vec3& d) const {
    return bottom + (top - bottom) * (0.5f * (d.y + 1.0f));
  }

  // The closest opaque surface along r (false: none), passing through thin panes: their
  // transmittances multiply `front` where met at t ≤ t_split, `back` beyond (a pane lies
  // outside the medium's interior, scene_file.cpp: t_split inside the medium segment tells
  // the panes before the medium from those after it). More than kMaxPanes crossings count
  // as opaque black (filters 0, no hit).
  bool intersect(const ray& r, surface_hit& hit, glm::vec3& front, glm::vec3& back,
                 float t_split) const {
    if (!has_surfaces()) return false;
    const float inf = std::numeric_limits<float>::infinity();
    if (surfaces->pane_count() == 0) return surfaces->intersect(r, inf, hit);
    bool blocked = false;
    if (cross_panes(r, inf, hit, blocked,
                    [&](float t, const glm::vec3& tau) { (t <= t_split ? front : back) *= tau; }))
      return true;
    if (blocked) front = back = glm::vec3(0.0f);
    return false;
  }

  // What reaches r.o from r.o + t_max·r.d through the surfaces: 0 if an opaque one is in
  // between, else the product of the panes' transmittances (the medium's part is apart).
  glm::vec3 visibility(const ray& r, float t_max) const {
    if (!has_surfaces()) return glm::vec3(1.0f);
    if (surfaces->pane_count() == 0) return glm::vec3(surfaces->unoccluded(r, t_max) ? 1.0f : 0.0f);
    glm::vec3 tr(1.0f);
    surface_hit h;
    bool blocked = false;
    if (cross_panes(r, t_max, h, blocked, [&](float, const glm::vec3& tau) { tr *= tau; }) ||
        blocked)
      return glm::vec3(0.0f);
    return tr;
  }
  static constexpr int kMaxPanes = 64;

 private:
  // The surfaces along r in (0, t_max), nearest first: on_pane(t, τ) for each pane crossed;
  // true at the first opaque one (in hit), false if there is none (blocked: more than
  // kMaxPanes panes). The search goes on just beyond each pane.
  template <typename OnPane>
  bool cross_panes(const ray& r, float t_max, surface_hit& hit, bool& blocked,
                   OnPane&& on_pane) const {
    float t_min = 0.0f;
    for (int i = 0; i < kMaxPanes; ++i) {
      if (!surfaces->intersect(r, t_max, hit, t_min)) return false;
      const material& m = surfaces->material_of(hit.material);
      if (!m.filters()) return true;
      on_pane(hit.t, m.transmittance);
      t_min = hit.t * (1.0f + 1e-6f) + 1e-6f;
    }
    blocked = true;
    return false;
  }

 public:
  // The part [t0, t1] of the ray inside the box (t ≥ 0); false if it misses.
  bool clip(const ray& r, float& t0, float& t1) const {
    t0 = 0.0f;
    t1 = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
      if (r.d[a] == 0.0f) {
        if (r.o[a] < box.lower[a] || r.o[a] > box.upper[a]) return false;
        continue;
      }
      const float inv = 1.0f / r.d[a];
      float ta = (box.lower[a] - r.o[a]) * inv, tb = (box.upper[a] - r.o[a]) * inv;
      if (ta > tb) std::swap(ta, tb);
      t0 = ta > t0 ? ta : t0;
      t1 = tb < t1 ? tb : t1;
    }
    return t0 < t1;
  }
};

// Pinhole camera: pixel (x, y) from the top-left, offset (u, v) ∈ [0, 1)²; with the testbed's
// view the direction is normalize(px, py, -1) of scenes.md exactly.
struct camera {
  int width = 64, height = 64;
  glm::vec3 eye{0.0f, 0.0f, 4.0f};
  glm::vec3 right{1.0f, 0.0f, 0.0f}, up{0.0f, 1.0f, 0.0f}, forward{0.0f, 0.0f, -1.0f};
  float tan_half_fov = std::tan(20.0f * smc::pi / 180.0f);

  camera() = default;
  camera(const view& v, int w, int h)
      : width(w),
        height(h),
        eye(v.eye),
        tan_half_fov(std::tan(0.5f * v.fov_degrees * smc::pi / 180.0f)) {
    forward = glm::normalize(v.look_at - v.eye);
    right = glm::normalize(glm::cross(forward, v.up));
    up = glm::cross(right, forward);
  }

  ray generate(int x, int y, float u, float v) const {
    const float px = (2.0f * (float(x) + u) / float(width) - 1.0f) * tan_half_fov *
                     (float(width) / float(height));
    const float py = (1.0f - 2.0f * (float(y) + v) / float(height)) * tan_half_fov;
    return {eye, glm::normalize(px * right + py * up + forward)};
  }
};

}  // namespace render
