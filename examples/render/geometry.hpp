// The surfaces of a scene: triangle meshes and quads in an Embree BVH (Debian libembree-dev),
// analytic spheres, each with a material (diffuse reflectance, emission, or a thin coloured
// pane's transmittance). Lights are the
// emitting shapes: paths hit them (implicit sampling, as in the paper's Figure 4) and, as an
// option, next-event estimation samples a point on them (area measure, sample_light).
#pragma once

#include "ray.hpp"

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace render {

struct material {
  glm::vec3 reflectance{0.0f};  // diffuse (Lambertian) albedo ρ, per channel in [0, 1)
  glm::vec3 emission{0.0f};     // radiance leaving the front side (quads) or the outside (spheres)
  // a thin pane (no reflection, no refraction): radiance crossing it, either way, is multiplied
  // by this; rays pass straight through (world::intersect, world::visibility)
  glm::vec3 transmittance{0.0f};
  bool filters() const {
    return transmittance.x > 0.0f || transmittance.y > 0.0f || transmittance.z > 0.0f;
  }
  bool emits() const { return emission.x > 0.0f || emission.y > 0.0f || emission.z > 0.0f; }
  bool reflects() const {
    return reflectance.x > 0.0f || reflectance.y > 0.0f || reflectance.z > 0.0f;
  }
};

struct surface_hit {
  float t = 0.0f;
  glm::vec3 position{0.0f};
  glm::vec3 normal{0.0f, 0.0f, 1.0f};  // unit, geometric, as the shape orients it
  std::uint32_t material = 0;
  std::int32_t light = -1;  // the emitter index (sample_light), or -1
};

// A point drawn on the emitters for next-event estimation, with its area density.
struct light_sample {
  glm::vec3 position{0.0f};
  glm::vec3 normal{0.0f};
  glm::vec3 emission{0.0f};
  float pdf_area = 0.0f;  // density over the area of all emitters, times the light choice
};

class geometry {
 public:
  geometry();
  ~geometry();
  geometry(const geometry&) = delete;
  geometry& operator=(const geometry&) = delete;

  std::uint32_t add_material(const material& m);
  // Triangles (indices into positions); front side: counter-clockwise, n = (v1-v0)×(v2-v0).
  void add_mesh(const std::vector<glm::vec3>& positions, const std::vector<glm::uvec3>& triangles,
                std::uint32_t material);
  // The parallelogram corner + a·edge0 + b·edge1, a, b ∈ [0, 1]; front normal edge0 × edge1.
  void add_quad(const glm::vec3& corner, const glm::vec3& edge0, const glm::vec3& edge1,
                std::uint32_t material);
  void add_sphere(const glm::vec3& centre, float radius, std::uint32_t material);
  // Builds the BVH; call once after adding shapes, before any query.
  void commit();

  // The closest hit with t ∈ (t_min, t_max), panes included; thread-safe after commit().
  bool intersect(const ray& r, float t_max, surface_hit& hit, float t_min = 0.0f) const;
  // True if nothing blocks the segment r.o + t·r.d, t ∈ (0, t_max).
  bool unoccluded(const ray& r, float t_max) const;

  const material& material_of(std::uint32_t m) const { return materials_[m]; }
  std::size_t triangle_count() const { return triangles_; }
  std::size_t sphere_count() const { return spheres_.size(); }
  bool empty() const { return triangles_ == 0 && spheres_.empty(); }
  // Shapes of a pane material (their crossings are looked for; without any, unoccluded()).
  std::size_t pane_count() const { return panes_; }

  // Emitters: a point on them ∝ emitted power (area × mean emission), from u ∈ [0, 1)³.
  std::size_t light_count() const { return lights_.size(); }
  light_sample sample_light(const glm::vec3& u) const;
  // The area density sample_light() returns for a point on light `light`.
  float light_pdf_area(std::int32_t light) const;

 private:
  struct sphere {
    glm::vec3 centre;
    float radius;
    std::uint32_t material;
    std::int32_t light;
  };
  struct mesh {
    std::vector<glm::vec3> normals;  // per triangle
    std::uint32_t material;
    std::int32_t light;  // quads only (meshes never emit)
  };
  struct emitter {
    enum class kind { quad, sphere } type;
    glm::vec3 a, b, c;  // quad: corner, edge0, edge1; sphere: centre, (radius, 0, 0)
    glm::vec3 emission;
    float area;
    float cdf;  // the light choice: CDF over lights ∝ power
  };
  static float sphere_hit(const sphere& s, const ray& r, float t_min);
  std::int32_t add_emitter(const emitter& e);
  void add_triangles(const std::vector<glm::vec3>& positions,
                     const std::vector<glm::uvec3>& triangles, std::uint32_t material,
                     std::int32_t light);

  struct embree_state;
  std::unique_ptr<embree_state> embree_;
  std::vector<material> materials_;
  std::vector<mesh> meshes_;  // by Embree geometry id
  std::vector<sphere> spheres_;
  std::vector<emitter> lights_;
  std::size_t triangles_ = 0, panes_ = 0;
  bool committed_ = false;
};

}  // namespace render
