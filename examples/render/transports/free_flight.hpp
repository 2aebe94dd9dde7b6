// A: analog free flight (eq. 7, Fig. 2): at every collision α·(G + (f - g)/p), from
// roulette_depth collisions on α·G + (f - g)/p with probability α (Russian roulette on the
// residual). Voxel media: delta tracking (participating_medium).
#pragma once

#include "../integrator.hpp"

namespace render {

// A free-flight vertex's in-scatter sample from the cache, and its light samples weighted by
// the distribution's pdf.
template <typename Strategy>
smc::vertex_sample<glm::vec3> integrator<Strategy>::cached_vertex(const glm::vec3& x,
                                                                  const glm::vec3& wo,
                                                                  smc::pcg32& rng,
                                                                  glm::vec3& direct) const {
  smc::lobe_table table;  // phase-aware: Φ at the cell centres (the product form)
  const auto d = inscatter_.distribution(x, wo, phase_, table);
  const smc::vertex_sample<glm::vec3> s = inscatter_.begin(x, d, next3(rng));
  direct = lights_.events(
      x, wo, phase_, [&](const glm::vec3& w) { return d.pdf(w); }, rng);
  return s;
}

// A loop: plain vertices (no cache) add β·(their offset) and multiply the throughput β by
// their weight; a cached vertex recurses (its record needs the radiance it traced), so the
// stack holds the cached vertices only (at most kMaxRecursion: cache_at()). A non-finite
// radiance (never made by these scenes) reaches the first cached vertex above it, whose
// finish() rejects it, or the pixel.
template <typename Strategy>
template <typename Rec>
glm::vec3 integrator<Strategy>::free_flight(ray r, path_context<Rec>& ctx, int bounce,
                                            float trace_pdf) const {
  smc::pcg32& rng = ctx.rng;
  glm::vec3 sum(0.0f), beta(1.0f);
  auto next = [&](const ray& child, float pdf, float) {
    return free_flight(child, ctx, bounce + 1, pdf);
  };
  for (;; ++bounce) {
    const extent e = trace_extent(r);
    beta *= e.front;
    const float t = e.medium ? collision(r, e, rng) : e.t1;
    if (!e.medium || !(t < e.t1)) {  // leaves the medium: the background or a surface
      if (!e.hit) return sum + beta * e.back * scene_.background(r.d);
      beta *= e.back;
      const plain_step b = surface_step(r, e, 1.0f, trace_pdf, ctx, bounce, next);
      sum += beta * b.L;
      if (!b.traced) return sum;
      beta *= b.weight;
      r = b.next;
      trace_pdf = b.pdf;
      continue;
    }
    if (bounce >= settings_.max_bounces) return sum;
    const glm::vec3 x = r.o + t * r.d;
    const float a = scene_.albedo;
    const bool roulette = bounce >= settings_.roulette_depth && a < 1.0f;
    if (Strategy::uses_cache && cache_at(bounce)) {
      glm::vec3 direct(0.0f);
      const smc::vertex_sample<glm::vec3> s = cached_vertex(x, -r.d, rng, direct);
      note(ctx.st, s);
      ctx.st.count_use(s, bounce);
      if (roulette && !(rng.next_float() < a)) return sum + beta * (a * (s.G + direct));
      const glm::vec3 L = next({x, s.direction()}, s.pdf, 1.0f);
      inscatter_.record(s, L, ctx.rec);
      const glm::vec3 v = inscatter_.value(s, L);
      return sum + beta * (roulette ? a * (s.G + direct) + (v - s.G) : a * (v + direct));
    }
    // plain MC: not recorded (begin_phase); its value a·(direct + (Φ/p)·L)
    const auto s = inscatter_.begin_phase(x, -r.d, phase_, next3(rng));
    const glm::vec3 direct = lights_.events(
        x, -r.d, phase_, [&](const glm::vec3& w) { return phase_.pdf(-r.d, w); }, rng);
    note(ctx.st, s);
    ctx.st.count_use(s, bounce);
    sum += beta * (a * direct);
    if (roulette && !(rng.next_float() < a)) return sum;
    beta *= (roulette ? 1.0f : a) * s.weight();
    r = {x, s.direction()};
    trace_pdf = s.pdf;
  }
}

}  // namespace render
