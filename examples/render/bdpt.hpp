// Bidirectional path tracing with participating media (Lafortune & Willems 1996; the MIS of
// Veach 1997, ch. 10, power heuristic β = 2): the paper's comparison in Figure 6. No cache.
//   Subpaths: a camera subpath z_0 (the eye), z_1, ... from the pixel's ray and a light
//   subpath y_0 (a point on the emitters ∝ power), y_1, ... leaving it cosine-distributed,
//   both by free flight (analog distances: delta tracking in voxel media; the vertex weight α
//   at medium vertices, Russian roulette with probability α from roulette_depth collisions on
//   and ρ_max at every diffuse surface, as the unidirectional estimators do).
//   Techniques (s light vertices, t ≥ 2 camera vertices): s = 0, z_{t-1} on an emitter;
//   s = 1, a new point on the emitters (next-event estimation); s ≥ 2, y_{s-1} joined to
//   z_{t-1}. Joins carry the surfaces' visibility, the thin panes' transmittance and the
//   medium's exact transmittance. The pinhole camera cannot be hit (t = 0) and light paths
//   are not splatted onto the image (t = 1): both are left out of the estimates and of the
//   MIS weights, which stay a partition of unity over the techniques used.
//   Densities are per area (surfaces) or volume (medium), including the transmittance of the
//   edge that samples a vertex (σ_t at medium vertices cancels in every ratio and is left
//   out); Russian roulette is not in them (any positive weights summing to one are unbiased).
// The background and the sun only camera subpaths find (escaping; one shadow ray per vertex):
// weight 1.
#pragma once

#include "lighting.hpp"
#include "scene.hpp"
#include "tracing.hpp"

#include <smc/math.hpp>
#include <smc/phase.hpp>
#include <smc/random.hpp>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

namespace render {

class bidirectional {
 public:
  bidirectional(const world& scene, int roulette_depth, int max_bounces)
      : scene_(scene),
        phase_(scene.anisotropy),
        lights_(scene.has_surfaces() && scene.surfaces->light_count() > 0),
        lighting_(scene, false),
        roulette_depth_(roulette_depth),
        max_bounces_(max_bounces) {}

  // Radiance arriving at r.o (the eye) along -r.d.
  glm::vec3 radiance(const ray& r, smc::pcg32& rng, path_stats& st) const {
    thread_local std::vector<vertex> camera_path, light_path;
    camera_path.clear();
    light_path.clear();
    vertex eye;
    eye.type = kind::camera;
    eye.p = r.o;
    camera_path.push_back(eye);
    glm::vec3 L = walk(r, glm::vec3(1.0f), 1.0f, camera_path, true, rng);
    if (lights_) {
      const light_sample ls = scene_.surfaces->sample_light(next3(rng));
      const glm::vec2 u{rng.next_float(), rng.next_float()};
      if (ls.pdf_area > 0.0f) {
        const vertex y0 = light_vertex(ls);
        light_path.push_back(y0);
        const smc::phase_sample ps = smc::cosine_lobe{ls.normal}.sample(ls.normal, u);
        if (ps.pdf > 0.0f)
          walk({ls.position + kSurfaceOffset * ls.normal, ps.direction},
               ls.emission * (glm::dot(ls.normal, ps.direction) / (ls.pdf_area * ps.pdf)), ps.pdf,
               light_path, false, rng);
      }
    }
    st.vertices += camera_path.size() + light_path.size() - 1;
    const int nz = int(camera_path.size()), ny = int(light_path.size());
    for (int t = 2; t <= nz; ++t) {
      const vertex& z = camera_path[std::size_t(t - 1)];
      if (t - 2 < max_bounces_ && z.scatters()) L += sun(camera_path, t, rng);
      // s = 0 and 1 need emitters; s ≥ 2 a light subpath of s vertices
      const int s_max = lights_ ? std::max(1, ny) : -1;
      for (int s = 0; s <= s_max; ++s) {
        if (s + t - 2 > max_bounces_) break;
        L += connect(camera_path, light_path, s, t, rng);
      }
    }
    return L;
  }

 private:
  enum class kind : std::uint8_t { camera, light, surface, medium };
  struct vertex {
    kind type = kind::medium;
    glm::vec3 p{0.0f};  // on a surface: offset to the side the path arrived from
    glm::vec3 n{0.0f};  // surfaces and lights: the geometric normal
    glm::vec3 beta{1.0f};
    glm::vec3 reflectance{0.0f}, emission{0.0f};
    std::int32_t light = -1;
    float pdf_fwd = 0.0f, pdf_rev = 0.0f;  // the subpath's own density, the other side's
    float t_in = 1.0f;  // the exact transmittance of the edge from the previous vertex
    bool scatters() const {
      return type == kind::medium ||
             (type == kind::surface &&
              (reflectance.x > 0.0f || reflectance.y > 0.0f || reflectance.z > 0.0f));
    }
    bool on_surface() const { return type == kind::surface || type == kind::light; }
  };

  static glm::vec3 towards(const vertex& from, const vertex& to) {
    return glm::normalize(to.p - from.p);
  }
  static vertex light_vertex(const light_sample& ls) {
    vertex v;
    v.type = kind::light;
    v.p = ls.position;
    v.n = ls.normal;
    v.emission = ls.emission;
    v.beta = ls.emission / ls.pdf_area;
    v.pdf_fwd = ls.pdf_area;
    return v;
  }

  // The scattering function at v between the directions wa and wb (unit, away from v): the
  // phase function (α is in the vertex's beta), or ρ/π on one side of a surface.
  float f(const vertex& v, const glm::vec3& wa, const glm::vec3& wb) const {
    if (v.type == kind::medium) return phase_.eval(wa, wb);
    if (v.type != kind::surface) return 0.0f;
    return glm::dot(v.n, wa) * glm::dot(v.n, wb) > 0.0f ? smc::inv_pi : 0.0f;  // × reflectance
  }
  // The solid-angle density v samples wb with, having arrived from wa (lights: emission).
  float pdf_dir(const vertex& v, const glm::vec3& wa, const glm::vec3& wb) const {
    switch (v.type) {
      case kind::medium:
        return phase_.pdf(wa, wb);
      case kind::light:
        return std::max(0.0f, glm::dot(v.n, wb)) * smc::inv_pi;
      case kind::surface: {
        if (!v.scatters()) return 0.0f;
        const float ca = glm::dot(v.n, wa), cb = glm::dot(v.n, wb);
        return ca * cb > 0.0f ? std::abs(cb) * smc::inv_pi : 0.0f;
      }
      default:
        return 0.0f;
    }
  }
  // A solid-angle density at `from` as a density of `to` (area or volume), times the edge's T.
  static float to_measure(float pdf, const vertex& from, const vertex& to, float T) {
    const glm::vec3 d = to.p - from.p;
    const float d2 = glm::dot(d, d);
    if (!(d2 > 0.0f)) return 0.0f;
    float g = T / d2;
    if (to.on_surface()) g *= std::abs(glm::dot(to.n, d)) / std::sqrt(d2);
    return pdf * g;
  }
  // |cos| at v toward w (1 in the medium).
  static float cosine(const vertex& v, const glm::vec3& w) {
    return v.on_surface() ? std::abs(glm::dot(v.n, w)) : 1.0f;
  }

  // Extends `path` from its last vertex along r (sampled with solid-angle density pdf,
  // throughput beta) until absorption, roulette or escape; a camera subpath returns the
  // background it escapes to.
  glm::vec3 walk(ray r, glm::vec3 beta, float pdf, std::vector<vertex>& path, bool camera,
                 smc::pcg32& rng) const {
    int bounces = 0;
    for (;;) {
      const extent e = trace_extent(scene_, r);
      const float t =
          e.medium ? sample_collision(scene_, r, e, rng) : std::numeric_limits<float>::infinity();
      vertex v;
      if (e.medium && t < e.t1) {
        v.type = kind::medium;
        v.p = r.o + t * r.d;
        v.t_in = exact_transmittance(scene_, r, e.t0, t);
        beta *= e.front * scene_.albedo;
      } else if (e.hit) {
        const material& m = scene_.surfaces->material_of(e.surface.material);
        v.type = kind::surface;
        v.n = e.surface.normal;
        v.p = e.surface.position + kSurfaceOffset * (glm::dot(v.n, r.d) < 0.0f ? v.n : -v.n);
        v.reflectance = m.reflectance;
        v.emission = m.emission;
        v.light = e.surface.light;
        v.t_in = e.medium ? exact_transmittance(scene_, r, e.t0, e.t1) : 1.0f;
        beta *= e.front * e.back;
      } else {
        return camera ? beta * e.front * e.back * scene_.background(r.d) : glm::vec3(0.0f);
      }
      v.beta = beta;
      v.pdf_fwd = to_measure(pdf, path.back(), v, v.t_in);
      path.push_back(v);
      if (bounces >= max_bounces_ || !v.scatters()) break;
      // scatter: the phase function, or a cosine lobe on the side the path arrived from
      const glm::vec3 wo = -r.d;
      const glm::vec2 u{rng.next_float(), rng.next_float()};
      smc::phase_sample ps;
      float q;
      if (v.type == kind::medium) {
        ps = phase_.sample(wo, u);
        beta *= phase_.eval(wo, ps.direction) / ps.pdf;
        q = bounces >= roulette_depth_ ? scene_.albedo : 1.0f;
      } else {
        const glm::vec3 n = glm::dot(v.n, wo) > 0.0f ? v.n : -v.n;
        ps = smc::cosine_lobe{n}.sample(wo, u);
        beta *= v.reflectance;  // ρ/π · cos / (cos/π)
        q = std::min(1.0f, max_component(v.reflectance));
      }
      if (!(ps.pdf > 0.0f) || !(rng.next_float() < q)) break;
      beta /= q;
      ++bounces;
      vertex& cur = path.back();
      vertex& prev = path[path.size() - 2];
      prev.pdf_rev =
          to_measure(pdf_dir(cur, ps.direction, towards(cur, prev)), cur, prev, cur.t_in);
      r = {cur.p, ps.direction};
      pdf = ps.pdf;
    }
    return glm::vec3(0.0f);
  }

  // What reaches a from b through surfaces, panes and medium (exact T): for joins.
  glm::vec3 transmission(const vertex& a, const vertex& b, float& T) const {
    const glm::vec3 d = b.p - a.p;
    const float dist = glm::length(d);
    const ray shadow{a.p, d / dist};
    const glm::vec3 vis = scene_.visibility(shadow, dist * (1.0f - 1e-4f));
    T = exact_transmittance(scene_, shadow, dist);
    return vis * T;
  }

  // The sun at z_{t-1} (one shadow ray, ratio tracking): only camera subpaths sample it.
  glm::vec3 sun(const std::vector<vertex>& z, int t, smc::pcg32& rng) const {
    if (!scene_.has_sun()) return glm::vec3(0.0f);
    const vertex& v = z[std::size_t(t - 1)];
    const glm::vec3 w = scene_.sun.direction, wa = towards(v, z[std::size_t(t - 2)]);
    const float fv = f(v, wa, w) * cosine(v, w);
    const glm::vec3 rho = v.type == kind::surface ? v.reflectance : glm::vec3(1.0f);
    return v.beta * rho * lighting_.sun(v.p, fv, rng);
  }

  // The estimate of technique (s, t), weighted by MIS.
  glm::vec3 connect(std::vector<vertex>& z, std::vector<vertex>& y, int s, int t,
                    smc::pcg32& rng) const {
    vertex& zt = z[std::size_t(t - 1)];
    const vertex& zp = z[std::size_t(t - 2)];
    glm::vec3 c(0.0f);
    vertex sampled;  // s = 1: the new light vertex
    float T = 1.0f;
    if (s == 0) {
      if (zt.light < 0 || !(glm::dot(zt.n, zp.p - zt.p) > 0.0f)) return c;
      c = zt.beta * zt.emission;
    } else {
      if (!zt.scatters()) return c;
      const vertex* ys;
      if (s == 1) {
        const light_sample ls = scene_.surfaces->sample_light(next3(rng));
        if (!(ls.pdf_area > 0.0f)) return c;
        sampled = light_vertex(ls);
        ys = &sampled;
      } else {
        ys = &y[std::size_t(s - 1)];
        if (!ys->scatters()) return c;
      }
      const glm::vec3 w = towards(zt, *ys);
      const glm::vec3 d = ys->p - zt.p;
      const float d2 = glm::dot(d, d);
      const glm::vec3 rho_z = zt.type == kind::surface ? zt.reflectance : glm::vec3(1.0f);
      const float fz = f(zt, towards(zt, zp), w) * cosine(zt, w);
      float fy;
      glm::vec3 rho_y(1.0f);
      if (s == 1) {
        fy = std::max(0.0f, -glm::dot(ys->n, w));  // emission leaves the front side
      } else {
        fy = f(*ys, towards(*ys, y[std::size_t(s - 2)]), -w) * cosine(*ys, w);
        if (ys->type == kind::surface) rho_y = ys->reflectance;
      }
      if (!(fz > 0.0f) || !(fy > 0.0f) || !(d2 > 0.0f)) return c;
      const glm::vec3 tr = transmission(zt, *ys, T);
      if (!(max_component(tr) > 0.0f)) return c;
      c = zt.beta * rho_z * ys->beta * rho_y * tr * (fz * fy / d2);
    }
    return c * mis_weight(z, y, s, t, &sampled, T);
  }

  // Veach's power heuristic over the techniques (s', t' ≥ 2) of this path, from the ratios of
  // the densities each side would have sampled the joined vertices with (pbrt-v3's scheme:
  // the four densities the join changes are set, the ratios walked, the values restored).
  float mis_weight(std::vector<vertex>& z, std::vector<vertex>& y, int s, int t, vertex* sampled,
                   float T) const {
    vertex& zt = z[std::size_t(t - 1)];
    vertex& zp = z[std::size_t(t - 2)];
    vertex* ys = s == 1 ? sampled : (s >= 2 ? &y[std::size_t(s - 1)] : nullptr);
    vertex* yp = s >= 2 ? &y[std::size_t(s - 2)] : nullptr;
    const float saved[4] = {zt.pdf_rev, zp.pdf_rev, ys ? ys->pdf_rev : 0.0f,
                            yp ? yp->pdf_rev : 0.0f};
    if (s == 0) {
      zt.pdf_rev = scene_.surfaces->light_pdf_area(zt.light);
      vertex as_light = zt;
      as_light.type = kind::light;
      zp.pdf_rev = to_measure(pdf_dir(as_light, glm::vec3(0.0f), towards(zt, zp)), zt, zp, zt.t_in);
    } else {
      const glm::vec3 wzy = towards(zt, *ys);
      const glm::vec3 from_y = yp ? towards(*ys, *yp) : glm::vec3(0.0f);
      zt.pdf_rev = to_measure(pdf_dir(*ys, from_y, -wzy), *ys, zt, T);
      zp.pdf_rev = to_measure(pdf_dir(zt, wzy, towards(zt, zp)), zt, zp, zt.t_in);
      ys->pdf_rev = to_measure(pdf_dir(zt, towards(zt, zp), wzy), zt, *ys, T);
      if (yp) yp->pdf_rev = to_measure(pdf_dir(*ys, -wzy, from_y), *ys, *yp, ys->t_in);
    }
    auto ratio = [](const vertex& v) {
      const float r = v.pdf_fwd > 0.0f ? v.pdf_rev / v.pdf_fwd : 0.0f;
      return double(r) * double(r);
    };
    double sum = 0.0, ri = 1.0;
    for (int i = t - 1; i >= 2; --i) sum += (ri *= ratio(z[std::size_t(i)]));
    ri = 1.0;
    for (int i = s - 1; i >= 0; --i)
      sum += (ri *= ratio(i == 0 && s == 1 ? *ys : y[std::size_t(i)]));
    zt.pdf_rev = saved[0];
    zp.pdf_rev = saved[1];
    if (ys) ys->pdf_rev = saved[2];
    if (yp) yp->pdf_rev = saved[3];
    return float(1.0 / (1.0 + sum));
  }

  const world& scene_;
  medium_phase phase_;
  bool lights_;
  lighting lighting_;  // the sun (the emitters are connected by the strategies)
  int roulette_depth_, max_bounces_;
};

}  // namespace render
