#include "geometry.hpp"

#include <embree3/rtcore.h>
#include <glm/geometric.hpp>
#include <smc/phase.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace render {

namespace {
constexpr float kPi = smc::pi;
float luminance(const glm::vec3& c) { return (c.x + c.y + c.z) / 3.0f; }

RTCRay to_embree(const ray& r, float t_max, float t_min = 0.0f) {
  RTCRay e;
  e.org_x = r.o.x;
  e.org_y = r.o.y;
  e.org_z = r.o.z;
  e.dir_x = r.d.x;
  e.dir_y = r.d.y;
  e.dir_z = r.d.z;
  e.tnear = t_min;
  e.tfar = t_max;
  e.time = 0.0f;
  e.mask = ~0u;
  e.id = 0;
  e.flags = 0;
  return e;
}
}  // namespace

// The nearest t > t_min where r meets the sphere, or +inf: |o + t d - c|² = R² with d unit
// gives t = -b ± sqrt(b² - (|oc|² - R²)).
float geometry::sphere_hit(const sphere& s, const ray& r, float t_min) {
  const glm::vec3 oc = r.o - s.centre;
  const float b = glm::dot(oc, r.d);
  const float disc = b * b - (glm::dot(oc, oc) - s.radius * s.radius);
  if (!(disc >= 0.0f)) return std::numeric_limits<float>::infinity();
  const float root = std::sqrt(disc);
  const float t = -b - root > t_min ? -b - root : -b + root;
  return t > t_min ? t : std::numeric_limits<float>::infinity();
}

struct geometry::embree_state {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  embree_state() {
    device = rtcNewDevice("threads=1");  // BVH build only; queries run on the render's threads
    if (!device) throw std::runtime_error("Embree: cannot create a device");
    scene = rtcNewScene(device);
  }
  ~embree_state() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

geometry::geometry() : embree_(std::make_unique<embree_state>()) {}
geometry::~geometry() = default;

std::uint32_t geometry::add_material(const material& m) {
  for (int c = 0; c < 3; ++c) {
    if (!(m.reflectance[c] >= 0.0f && m.reflectance[c] < 1.0f))
      throw std::invalid_argument("material: reflectance must be in [0, 1)");
    if (!(m.emission[c] >= 0.0f && std::isfinite(m.emission[c])))
      throw std::invalid_argument("material: emission must be finite and >= 0");
    if (!(m.transmittance[c] >= 0.0f && m.transmittance[c] <= 1.0f))
      throw std::invalid_argument("material: transmittance must be in [0, 1]");
  }
  if (m.filters() && (m.reflects() || m.emits()))
    throw std::invalid_argument(
        "material: a pane (transmittance) neither reflects nor emits (thin filters only)");
  materials_.push_back(m);
  return std::uint32_t(materials_.size() - 1);
}

std::int32_t geometry::add_emitter(const emitter& e) {
  lights_.push_back(e);
  return std::int32_t(lights_.size() - 1);
}

void geometry::add_triangles(const std::vector<glm::vec3>& positions,
                             const std::vector<glm::uvec3>& triangles, std::uint32_t m,
                             std::int32_t light) {
  if (committed_) throw std::logic_error("geometry: shapes added after commit()");
  if (m >= materials_.size()) throw std::invalid_argument("mesh: unknown material");
  if (triangles.empty()) throw std::invalid_argument("mesh: no triangles");
  for (const auto& p : positions)
    if (!(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)))
      throw std::invalid_argument("mesh: a vertex position is not finite");
  mesh me{{}, m, light};
  me.normals.reserve(triangles.size());
  for (const auto& t : triangles) {
    if (t.x >= positions.size() || t.y >= positions.size() || t.z >= positions.size())
      throw std::invalid_argument("mesh: a triangle index is out of range");
    const glm::vec3 n =
        glm::cross(positions[t.y] - positions[t.x], positions[t.z] - positions[t.x]);
    const float len = glm::length(n);
    me.normals.push_back(len > 0.0f ? n / len : glm::vec3(0.0f, 0.0f, 1.0f));
  }
  RTCGeometry g = rtcNewGeometry(embree_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
      g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), positions.size()));
  auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), triangles.size()));
  if (!v || !idx) throw std::runtime_error("Embree: cannot allocate a mesh");
  for (std::size_t i = 0; i < positions.size(); ++i)
    for (int c = 0; c < 3; ++c) v[3 * i + std::size_t(c)] = positions[i][c];
  for (std::size_t i = 0; i < triangles.size(); ++i)
    for (int c = 0; c < 3; ++c) idx[3 * i + std::size_t(c)] = triangles[i][c];
  rtcCommitGeometry(g);
  const unsigned id = rtcAttachGeometry(embree_->scene, g);
  rtcReleaseGeometry(g);
  if (id != meshes_.size()) throw std::logic_error("Embree: unexpected geometry id");
  meshes_.push_back(std::move(me));
  triangles_ += triangles.size();
  if (materials_[m].filters()) ++panes_;
}

void geometry::add_mesh(const std::vector<glm::vec3>& positions,
                        const std::vector<glm::uvec3>& triangles, std::uint32_t m) {
  if (m < materials_.size() && materials_[m].emits())
    throw std::invalid_argument(
        "mesh: emitting meshes are not supported (next-event estimation could not sample "
        "them); use quads or spheres as lights");
  add_triangles(positions, triangles, m, -1);
}

void geometry::add_quad(const glm::vec3& corner, const glm::vec3& e0, const glm::vec3& e1,
                        std::uint32_t m) {
  if (committed_) throw std::logic_error("geometry: shapes added after commit()");
  if (m >= materials_.size()) throw std::invalid_argument("quad: unknown material");
  const float area = glm::length(glm::cross(e0, e1));
  if (!(area > 0.0f) || !std::isfinite(area) || !std::isfinite(corner.x + corner.y + corner.z))
    throw std::invalid_argument("quad: its edges must span a non-empty, finite parallelogram");
  // the triangles first: the emitter is registered only once its shape exists
  const bool emits = materials_[m].emits();
  add_triangles({corner, corner + e0, corner + e0 + e1, corner + e1}, {{0, 1, 2}, {0, 2, 3}}, m,
                emits ? std::int32_t(lights_.size()) : -1);
  if (emits) add_emitter({emitter::kind::quad, corner, e0, e1, materials_[m].emission, area, 0.0f});
}

void geometry::add_sphere(const glm::vec3& centre, float radius, std::uint32_t m) {
  if (committed_) throw std::logic_error("geometry: shapes added after commit()");
  if (m >= materials_.size()) throw std::invalid_argument("sphere: unknown material");
  if (!(radius > 0.0f) || !std::isfinite(4.0f * kPi * radius * radius) ||
      !std::isfinite(centre.x + centre.y + centre.z))
    throw std::invalid_argument("sphere: needs a finite centre and a radius > 0 of finite area");
  std::int32_t light = -1;
  if (materials_[m].emits())
    light =
        add_emitter({emitter::kind::sphere, centre, glm::vec3(radius, 0.0f, 0.0f), glm::vec3(0.0f),
                     materials_[m].emission, 4.0f * kPi * radius * radius, 0.0f});
  spheres_.push_back({centre, radius, m, light});
  if (materials_[m].filters()) ++panes_;
}

void geometry::commit() {
  rtcCommitScene(embree_->scene);
  // the light choice ∝ power: area × mean emission
  double total = 0.0;
  for (const auto& l : lights_) total += double(l.area) * double(luminance(l.emission));
  double acc = 0.0;
  for (auto& l : lights_) {
    acc += double(l.area) * double(luminance(l.emission));
    l.cdf = float(acc / total);
  }
  if (!lights_.empty()) lights_.back().cdf = 1.0f;
  committed_ = true;
}

bool geometry::intersect(const ray& r, float t_max, surface_hit& hit, float t_min) const {
  bool found = false;
  float best = t_max;
  if (triangles_ > 0) {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    RTCRayHit rh;
    rh.ray = to_embree(r, t_max, t_min);
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(embree_->scene, &ctx, &rh);
    if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID && rh.ray.tfar > t_min) {
      const mesh& me = meshes_[rh.hit.geomID];
      best = rh.ray.tfar;
      hit.t = best;
      hit.normal = me.normals[rh.hit.primID];
      hit.material = me.material;
      hit.light = me.light;
      found = true;
    }
  }
  for (const sphere& s : spheres_) {
    const float t = sphere_hit(s, r, t_min);
    if (!(t < best)) continue;
    best = t;
    hit.t = t;
    hit.normal = glm::normalize(r.o + t * r.d - s.centre);
    hit.material = s.material;
    hit.light = s.light;
    found = true;
  }
  if (found) hit.position = r.o + hit.t * r.d;
  return found;
}

bool geometry::unoccluded(const ray& r, float t_max) const {
  // any hit ends the query (Embree's occlusion test), not the closest one
  for (const sphere& s : spheres_)
    if (sphere_hit(s, r, 0.0f) < t_max) return false;
  if (triangles_ == 0) return true;
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay e = to_embree(r, t_max);
  rtcOccluded1(embree_->scene, &ctx, &e);
  return e.tfar >= 0.0f;  // Embree sets tfar to -inf on a hit
}

light_sample geometry::sample_light(const glm::vec3& u) const {
  light_sample ls;
  if (lights_.empty()) return ls;
  const auto it = std::lower_bound(lights_.begin(), lights_.end(), u.x,
                                   [](const emitter& e, float x) { return e.cdf <= x; });
  const std::size_t i = std::min(std::size_t(it - lights_.begin()), lights_.size() - 1);
  const emitter& e = lights_[i];
  if (e.type == emitter::kind::quad) {
    ls.position = e.a + u.y * e.b + u.z * e.c;
    ls.normal = glm::normalize(glm::cross(e.b, e.c));
  } else {
    ls.normal = smc::sample_uniform_sphere({u.y, u.z});  // uniform in area on the sphere
    ls.position = e.a + e.b.x * ls.normal;
  }
  ls.emission = e.emission;
  ls.pdf_area = light_pdf_area(std::int32_t(i));
  return ls;
}

float geometry::light_pdf_area(std::int32_t light) const {
  if (light < 0 || std::size_t(light) >= lights_.size()) return 0.0f;
  const std::size_t i = std::size_t(light);
  const float p = lights_[i].cdf - (i > 0 ? lights_[i - 1].cdf : 0.0f);
  return p / lights_[i].area;
}

}  // namespace render
