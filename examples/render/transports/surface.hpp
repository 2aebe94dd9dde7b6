// The reference integrator's surface vertices (docs/method.md, "Surfaces"): a segment ends at
// the closest surface or escapes to the background; an emitter's front adds its emission
// (weighted against next-event estimation); a diffuse surface continues with Russian roulette
// (probability continue_scale·ρ_max) through smc::surface_estimator inside the cache's box, by
// cosine sampling outside it and for plain MC.
#pragma once

#include "../integrator.hpp"

namespace render {

template <typename Strategy>
auto integrator<Strategy>::at_surface(const ray& r, const extent& e, float continue_scale,
                                      float trace_pdf, int bounce) const -> surface_point {
  const surface_hit& h = e.surface;
  surface_point p;
  p.m = &scene_.surfaces->material_of(h.material);
  const float cos_o = -glm::dot(h.normal, r.d);
  if (p.m->emits() && cos_o > 0.0f)
    p.emitted = p.m->emission * lights_.emission_weight(r, h, trace_pdf);
  p.scatters = p.m->reflects() && bounce < settings_.max_bounces;
  p.n = cos_o > 0.0f ? h.normal : -h.normal;
  p.x = h.position + kSurfaceOffset * p.n;
  p.q = std::min(1.0f, continue_scale * max_component(p.m->reflectance));
  return p;
}

// Whether a surface vertex reads the cache: inside the medium's box, up to cache_bounces.
template <typename Strategy>
bool integrator<Strategy>::cached_surface(const surface_point& p, int bounce) const {
  return Strategy::uses_cache && p.scatters && cache_at(bounce) && scene_.box.contains(p.x);
}

// A plain (uncached) surface vertex: its emission, light samples and, with probability q, a
// cosine-sampled continuation weighted ρ/q.
template <typename Strategy>
auto integrator<Strategy>::plain_surface(const ray& r, const surface_point& p, smc::pcg32& rng,
                                         path_stats& st) const -> plain_step {
  plain_step b;
  b.L = p.emitted;
  if (!p.scatters) return b;
  const smc::cosine_lobe lobe{p.n};
  const glm::vec3& rho = p.m->reflectance;
  b.L +=
      rho * lights_.events(
                p.x, -r.d, lobe, [&](const glm::vec3& w) { return p.q * lobe.pdf(-r.d, w); }, rng);
  if (!(rng.next_float() < p.q)) return b;
  const glm::vec3 u = next3(rng);
  const smc::phase_sample ps = lobe.sample(-r.d, {u.y, u.z});
  ++st.vertices;
  b.weight = rho * (1.0f / p.q);
  b.next = ray{p.x, ps.direction};
  b.pdf = p.q * ps.pdf;
  b.traced = true;
  return b;
}

// The radiance a ray brings from where it leaves the medium, through the panes after it: the
// background, or the surface it hits. trace(child, pdf, weight) returns the radiance along
// child, which the bounce traced with density pdf and weights by `weight` (its largest
// channel: the factor of the child's throughput, for the weight window).
template <typename Strategy>
template <typename Rec, typename Trace>
glm::vec3 integrator<Strategy>::exit_radiance(const ray& r, const extent& e, float continue_scale,
                                              float trace_pdf, path_context<Rec>& ctx, int bounce,
                                              Trace&& trace) const {
  if (!e.hit) return e.back * scene_.background(r.d);
  const plain_step b = surface_step(r, e, continue_scale, trace_pdf, ctx, bounce, trace);
  return e.back * (b.traced ? b.L + b.weight * trace(b.next, b.pdf, max_component(b.weight)) : b.L);
}

// The surface vertex at the end of r as a step: a cached one is estimated whole (it traces
// through `trace`) and continues no further; a plain one returns its continuation.
template <typename Strategy>
template <typename Rec, typename Trace>
auto integrator<Strategy>::surface_step(const ray& r, const extent& e, float continue_scale,
                                        float trace_pdf, path_context<Rec>& ctx, int bounce,
                                        Trace&& trace) const -> plain_step {
  const surface_point p = at_surface(r, e, continue_scale, trace_pdf, bounce);
  if (!cached_surface(p, bounce)) return plain_surface(r, p, ctx.rng, ctx.st);
  plain_step b;
  b.L = cached_surface_radiance(r, p, ctx, trace);
  return b;
}

// A cached surface vertex (surface_estimator): G always, the residual (f - g)/p with
// probability q (residual roulette); the record goes to the same cache.
template <typename Strategy>
template <typename Rec, typename Trace>
glm::vec3 integrator<Strategy>::cached_surface_radiance(const ray& r, const surface_point& p,
                                                        path_context<Rec>& ctx,
                                                        Trace&& trace) const {
  const glm::vec3& rho = p.m->reflectance;
  const float q = p.q;
  const surface_vertex v = cached_surface_vertex(r, p, ctx.rng);
  const glm::vec3 L = p.emitted + rho * v.direct;
  if (!v.sample) return L + rho * v.G;
  const smc::vertex_sample<glm::vec3>& s = *v.sample;
  note(ctx.st, s);
  glm::vec3 Li(0.0f);
  if (s.traced()) {
    Li = trace(ray{p.x, s.direction()}, q * s.pdf, max_component(rho) * s.weight() / q);
    surface_.record(s, Li, ctx.rec);
  }
  return L + rho * (v.G + (surface_.value(s, Li) - v.G) * (1.0f / q));
}

// Its distribution's part: the light samples weighted by q·pdf, G, and the sample drawn with
// probability q.
template <typename Strategy>
auto integrator<Strategy>::cached_surface_vertex(const ray& r, const surface_point& p,
                                                 smc::pcg32& rng) const -> surface_vertex {
  const smc::surface_lobe lobe{p.n};
  smc::lobe_table table;
  const auto d = surface_.distribution(p.x, -r.d, lobe, table);
  surface_vertex v;
  v.direct = lights_.events(
      p.x, -r.d, lobe, [&](const glm::vec3& w) { return p.q * d.pdf(w); }, rng);
  v.G = d.integral();
  if (rng.next_float() < p.q) v.sample = surface_.begin(p.x, d, next3(rng));
  return v;
}

}  // namespace render
