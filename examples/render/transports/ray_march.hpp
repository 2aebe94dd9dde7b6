// B: stochastic ray marching (eq. 8-9): steps of optical depth `optical_step`; the scattering
// point in a step is drawn ∝ e^{-σ_t s} on [0, Δ]; one new ray per step over the 1 + 4π
// domain; every step records.
#pragma once

#include "../integrator.hpp"

namespace render {

template <typename Strategy>
template <typename Rec>
glm::vec3 integrator<Strategy>::march_ray(const ray& r, path_context<Rec>& ctx, int bounce) const {
  if (bounce >= kMaxRecursion) return free_flight(r, ctx, bounce, 0.0f);
  const extent e = trace_extent(r);
  if (!e.medium) return e.front * march_exit(r, e, ctx, bounce);
  return e.front * march(r, e, e.t0, ctx, bounce);
}

template <typename Strategy>
template <typename Rec>
glm::vec3 integrator<Strategy>::march_exit(const ray& r, const extent& e, path_context<Rec>& ctx,
                                           int bounce) const {
  return exit_radiance(r, e, 1.0f, 0.0f, ctx, bounce, [&](const ray& child, float, float) {
    return march_ray(child, ctx, bounce + 1);
  });
}

// Steps along the ray in a loop, kept on a per-thread stack of steps (reused: no allocation
// once it has grown) until the radiance behind them is known; then recorded and valued
// backwards, as the recursion over single steps would (the same draws and records, in the same
// order), with one stack frame per ray (a ray through a deep medium takes thousands of steps).
// A scattered step's ray pushes its steps above these.
template <typename Strategy>
template <typename Rec>
glm::vec3 integrator<Strategy>::march(const ray& r, const extent& e, float t,
                                      path_context<Rec>& ctx, int bounce) const {
  smc::pcg32& rng = ctx.rng;
  struct kept {
    typename smc::step_estimator<Strategy>::sample step;
    glm::vec3 sun;
  };
  thread_local std::vector<kept> steps;
  const std::size_t first = steps.size();
  glm::vec3 L(0.0f);
  for (;;) {
    if (!(t < e.t1)) {
      L = march_exit(r, e, ctx, bounce);
      break;
    }
    // the step's σ: the run's at t (an empty run is passed whole)
    const participating_medium::run run = medium_.run_at(r, t, e.t1);
    const float sigma = run.sigma, t_end = run.t_end;
    if (!(sigma > 0.0f)) {
      t = t_end;
      continue;
    }
    const float len = std::min(settings_.optical_step / sigma, t_end - t);
    const float k_t = std::exp(-sigma * len);
    const float k_s = (1.0f - k_t) * scene_.albedo;
    const glm::vec3 x =
        r.o + (t + std::min(truncated_exp_sample(rng, 1.0f - k_t, sigma), len)) * r.d;
    const glm::vec4 u{rng.next_float(), rng.next_float(), rng.next_float(), rng.next_float()};
    const auto s = step_.begin(x, r.d, k_t, k_s, phase_, u);
    note(ctx.st, s);
    // the sun's share of k_s·L_i, at the step's point (x ∝ σ e^{-σ s} on the step)
    glm::vec3 sun(0.0f);
    if (lights_.sun() && k_s > 0.0f && bounce < settings_.max_bounces)
      sun = k_s * lights_.sun_event(x, -r.d, phase_, rng);
    steps.push_back({s, sun});
    if (s.scattered) {
      if (bounce < settings_.max_bounces) L = march_ray({x, s.direction()}, ctx, bounce + 1);
      break;
    }
    t += len;
  }
  for (std::size_t i = steps.size(); i-- > first;) {  // indices: the recursion may reallocate
    step_.record(steps[i].step, L, ctx.rec);
    L = step_.value(steps[i].step, L) + steps[i].sun;
  }
  steps.resize(first);
  return L;
}

}  // namespace render
