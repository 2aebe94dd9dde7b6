// C: the ray control variate (docs/method.md, "The ray control variate"; smc::ray_estimator)
// on every segment in the medium (by default free flight below the camera segment in voxel
// and optically deep media, settings.deep): T·L_end + W·∫G' + (W/s)·Σ_j (L̂_i(x_j) - G'(x_j)),
// the forced points stratified along the segment, s continuations in expectation chosen by
// the splitting policy (smc/splitting.hpp): s = camera_split·W on the camera segment, below it
// roulette on the residual within the weight window on the path's throughput (docs/method.md,
// "Deep media: bounded weights"), or the efficiency policy (EARS-style, from the leaves'
// residual moments and the pixel's variance and cost in the path context's pixel_guide).
#pragma once

#include "../integrator.hpp"

namespace render {

template <typename Strategy>
template <typename Rec>
glm::vec3 integrator<Strategy>::ray_cv(const ray& r, path_context<Rec>& ctx, int bounce, float beta,
                                       float trace_pdf) const {
  const extent e = trace_extent(r);
  return e.front * ray_cv(r, e, ctx, bounce, beta, trace_pdf);
}

template <typename Strategy>
template <typename Rec>
glm::vec3 integrator<Strategy>::ray_cv(const ray& r, const extent& e, path_context<Rec>& ctx,
                                       int bounce, float beta, float trace_pdf) const {
  smc::pcg32& rng = ctx.rng;
  auto next = [&](float scale) {
    return [&, scale](const ray& child, float pdf, float weight) {
      return below(child, ctx, bounce + 1, beta * scale * weight, pdf);
    };
  };
  if (!e.medium) return exit_radiance(r, e, 1.0f, trace_pdf, ctx, bounce, next(1.0f));
  ++ctx.st.segments;
  const glm::vec2 u{rng.next_float(), rng.next_float()};
  const smc::ray_estimator<Strategy>& est = bounce == 0 ? ray_ : deep_;
  smc::lobe_table* table = *settings_.phase_aware ? &lobe_table_at(bounce) : nullptr;
  auto begin = [&](const auto& policy) {
    // a homogeneous segment is one piece, which the estimator's single-piece overload folds
    if (medium_.homogeneous())
      return est.begin(r.o, r.d, e.t0, e.t1, medium_.sigma_t(), scene_.albedo, policy, u, phase_,
                       table);
    const auto& p = pieces(r, e);  // the medium's runs (voxels: exact, by 3D-DDA)
    return est.begin(r.o, r.d, e.t0, p.data(), std::uint32_t(p.size()), policy, u, phase_, table);
  };
  // efficiency: EARS below the camera segment; on it too unless camera_split fixes it
  const bool efficient = *settings_.splitting == splitting_kind::efficiency &&
                         ctx.guide.variance > 0.0f &&
                         !(bounce == 0 && *settings_.camera_split != 1.0f);
  // s = camera_split·W on the camera segment; below it roulette on the residual (s = W)
  // within the weight window on β
  const auto seg =
      efficient
          ? begin(efficiency(beta, ctx.guide, bounce))
          : begin(bounce == 0 ? smc::weight_window{1.0f, *settings_.camera_split}
                              : smc::weight_window{
                                    beta, 1.0f, settings_.window_low / *settings_.camera_split,
                                    settings_.window_high / *settings_.camera_split});
  // the radiance behind the segment, weighted T in the base: a surface bounce there is traced
  // with probability T·ρ_max (the T·L_end term stays unbiased, analog in T)
  const float T = seg.transmittance;
  glm::vec3 result =
      !e.hit ? seg.base(e.back * scene_.background(r.d))
             : (T > 0.0f ? seg.base(exit_radiance(r, e, T, trace_pdf, ctx, bounce, next(T)))
                         : seg.base(glm::vec3(0.0f)));
  if (bounce >= settings_.max_bounces) return result;
  for (std::uint32_t j = 0; j < seg.continuations; ++j) {
    // one leaf lookup for the continuation and its light sample's MIS weight
    glm::vec3 direct(0.0f);
    typename smc::ray_estimator<Strategy>::continuation c;
    if constexpr (Strategy::uses_cache) {
      const auto d = est.distribution(seg, j, phase_, table);
      c = est.scatter(seg, j, d, next3(rng));
      direct = lights_.events(
          c.position(), -r.d, phase_, [&](const glm::vec3& w) { return d.pdf(w); }, rng);
    } else {
      c = est.scatter(seg, j, phase_, next3(rng));
      direct = lights_.events(
          c.position(), -r.d, phase_, [&](const glm::vec3& w) { return phase_.pdf(-r.d, w); }, rng);
    }
    note(ctx.st, c.scatter);
    ctx.st.count_use(c.scatter, bounce);
    const glm::vec3 L =
        below({c.position(), c.direction()}, ctx, bounce + 1, beta * c.weight(), c.scatter.pdf);
    result += est.finish(c, L, ctx.rec) + direct * c.continuation_weight;
  }
  return result;
}

template <typename Strategy>
template <typename Rec>
glm::vec3 integrator<Strategy>::below(const ray& r, path_context<Rec>& ctx, int bounce, float beta,
                                      float trace_pdf) const {
  if (*settings_.deep == estimator_kind::free_flight || bounce >= kMaxRecursion)
    return free_flight(r, ctx, bounce, trace_pdf);
  return ray_cv(r, ctx, bounce, beta, trace_pdf);
}

// The efficiency policy of one segment: splitting (s > 1) only on the camera segment, so that
// the path tree cannot grow without bound (s_max ≤ 1 below it: roulette only).
template <typename Strategy>
smc::efficiency_splitting integrator<Strategy>::efficiency(float beta, const pixel_guide& guide,
                                                           int bounce) const {
  smc::efficiency_splitting policy;
  policy.throughput = beta;
  policy.pixel_variance = guide.variance;
  policy.pixel_cost = guide.cost;
  policy.continuation_cost = guide.continuation_cost;
  policy.s_min = settings_.s_min;
  policy.s_max = bounce == 0 ? settings_.s_max : std::min(settings_.s_max, 1.0f);
  return policy;
}

// The lobe table of the ray-cv segment at `bounce` (phase-aware): one per recursion depth and
// thread, so a segment's table outlives the continuations below it and no frame holds one.
template <typename Strategy>
smc::lobe_table& integrator<Strategy>::lobe_table_at(int bounce) {
  thread_local std::deque<smc::lobe_table> tables;  // a deque: growing keeps references
  while (tables.size() <= std::size_t(bounce)) tables.emplace_back();
  return tables[std::size_t(bounce)];
}

}  // namespace render
