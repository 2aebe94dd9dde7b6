// The light sampling every transport shares (docs/method.md, "Next-event estimation with
// emitters", "A directional light"): at a vertex x with lobe Φ(ω_o, ·) (a phase function or a
// surface's cosine lobe),
//   next_event  one point on the emitters, f·T·L_e/(p_light + p_trace): the balance
//               heuristic's share of the light technique, p_trace(ω) the density the vertex
//               traces ω with;
//   sun         E·Φ(ω_o, ω_sun)·T toward the directional light (a delta: only this technique
//               finds it, no MIS);
//   emission_weight  the tracing technique's complementary weight for emission a traced
//               direction hits.
// The reference integrator and BDPT (its camera subpaths' sun) both use it.
#pragma once

#include "geometry.hpp"
#include "ray.hpp"
#include "scene.hpp"
#include "tracing.hpp"

#include <smc/random.hpp>

#include <glm/geometric.hpp>

#include <cmath>
#include <limits>

namespace render {

class lighting {
 public:
  // nee: next-event estimation of the emitters (on only if the scene has some).
  lighting(const world& scene, bool nee)
      : scene_(&scene),
        nee_(nee && scene.has_surfaces() && scene.surfaces->light_count() > 0),
        sun_(scene.has_sun()) {}

  bool nee() const { return nee_; }
  bool sun() const { return sun_; }

  // Every light sample of a vertex: the emitters' (with NEE) and the sun's (if any).
  template <typename Lobe, typename TracePdf>
  glm::vec3 events(const glm::vec3& x, const glm::vec3& wo, const Lobe& lobe, TracePdf&& trace_pdf,
                   smc::pcg32& rng) const {
    glm::vec3 L(0.0f);
    if (nee_) L += next_event(x, wo, lobe, trace_pdf, rng);
    if (sun_) L += sun_event(x, wo, lobe, rng);
    return L;
  }

  template <typename Lobe>
  glm::vec3 sun_event(const glm::vec3& x, const glm::vec3& wo, const Lobe& lobe,
                      smc::pcg32& rng) const {
    return sun(x, lobe.eval(wo, scene_->sun.direction), rng);
  }
  // The sun at x for the lobe's value f toward it: E·f·T, one shadow ray (ratio tracking).
  glm::vec3 sun(const glm::vec3& x, float f, smc::pcg32& rng) const {
    if (!(f > 0.0f)) return glm::vec3(0.0f);
    const ray shadow{x, scene_->sun.direction};
    const float inf = std::numeric_limits<float>::infinity();
    const glm::vec3 vis = scene_->visibility(shadow, inf);
    if (!(max_component(vis) > 0.0f)) return glm::vec3(0.0f);
    return scene_->sun.radiance * vis * (f * transmittance(*scene_, shadow, inf, rng));
  }

  template <typename Lobe, typename TracePdf>
  glm::vec3 next_event(const glm::vec3& x, const glm::vec3& wo, const Lobe& lobe,
                       TracePdf&& trace_pdf, smc::pcg32& rng) const {
    const light_sample ls = scene_->surfaces->sample_light(next3(rng));
    const glm::vec3 d = ls.position - x;
    const float dist2 = glm::dot(d, d), dist = std::sqrt(dist2);
    if (!(dist > 0.0f)) return glm::vec3(0.0f);
    const glm::vec3 w = d / dist;
    const float cos_l = -glm::dot(ls.normal, w), f = lobe.eval(wo, w);
    if (!(cos_l > 0.0f) || !(f > 0.0f)) return glm::vec3(0.0f);
    const ray shadow{x, w};
    const glm::vec3 vis = scene_->visibility(shadow, dist * (1.0f - 1e-4f));
    if (!(max_component(vis) > 0.0f)) return glm::vec3(0.0f);
    const float p_light = ls.pdf_area * dist2 / cos_l;
    return ls.emission * vis *
           (f * transmittance(*scene_, shadow, dist, rng) / (p_light + trace_pdf(w)));
  }

  // The tracing technique's balance weight for emission hit at the end of r, which a vertex
  // traced with density trace_pdf (0: a camera ray, or no NEE: weight 1).
  float emission_weight(const ray& r, const surface_hit& h, float trace_pdf) const {
    if (!nee_ || !(trace_pdf > 0.0f) || h.light < 0) return 1.0f;
    const float cos_l = std::abs(glm::dot(h.normal, r.d));
    const float p_light = scene_->surfaces->light_pdf_area(h.light) * h.t * h.t / cos_l;
    return p_light > 0.0f ? trace_pdf / (trace_pdf + p_light) : 1.0f;
  }

 private:
  const world* scene_;
  bool nee_, sun_;
};

}  // namespace render
