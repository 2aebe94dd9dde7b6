// The `testbed` scene of docs/scenes.md (the paper's §5 test-bed, made exact): a box
// [-1, 1]^3 of homogeneous isotropic medium, σ_t = 3, albedo α, lit by a gradient background
// at infinity, seen by a pinhole camera at (0, 0, 4) looking down -z with a 40° vertical FOV.
#pragma once

#include <smc/octree.hpp>

#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include <cmath>
#include <string>

namespace render {

struct ray {
  glm::vec3 o;
  glm::vec3 d;  // unit
};

struct testbed {
  float sigma_t = 3.0f;
  float albedo = 0.8f;
  smc::aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  glm::vec3 top{1.0f, 0.85f, 0.6f};
  glm::vec3 bottom{0.1f, 0.25f, 0.6f};

  // A constant background c (the energy-conservation check: at α = 1 every pixel is c).
  static testbed constant_background(float albedo, glm::vec3 c) {
    testbed s;
    s.albedo = albedo;
    s.top = s.bottom = c;
    return s;
  }

  // L_b(ω) = bottom + (top - bottom)·(ω_y + 1)/2, ω the escaping ray's travel direction.
  glm::vec3 background(const glm::vec3& d) const {
    return bottom + (top - bottom) * (0.5f * (d.y + 1.0f));
  }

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

// Pinhole camera of scenes.md: pixel (x, y) from the top-left, offset (u, v) ∈ [0, 1)².
struct camera {
  int width = 64, height = 64;
  glm::vec3 eye{0.0f, 0.0f, 4.0f};
  float tan_half_fov = std::tan(20.0f * 3.14159265358979f / 180.0f);

  ray generate(int x, int y, float u, float v) const {
    const float px = (2.0f * (float(x) + u) / float(width) - 1.0f) * tan_half_fov *
                     (float(width) / float(height));
    const float py = (1.0f - 2.0f * (float(y) + v) / float(height)) * tan_half_fov;
    return {eye, glm::normalize(glm::vec3(px, py, -1.0f))};
  }
};

}  // namespace render
