// The ray control variate (ray_estimator.hpp): unbiased against exact integrals for several
// media (homogeneous, pieces of different σ_t and albedo), both kinds of G', every strategy,
// cache bounds smaller and larger than the medium, roulette and splitting; its continuations
// and their stratified positions; and the residual moments the splitting policies read.
#include "smc/random.hpp"
#include "smc/ray_estimator.hpp"

#include "fields.hpp"
#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <glm/geometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

using namespace smc;
using smc_test::field_kind;

namespace {

constexpr double kBatchZ = smc_test::batch_stat::z_threshold;
const glm::dvec3 kWeights(1.0, 2.0, 3.0);

// The radiance arriving at x from ω: a directional field scaled by a linear function of x,
// so the in-scattered radiance is A·b(x) with A = ∫ field Φ (exact, fields.hpp).
double spatial(const glm::vec3& x) { return 1.0 + 0.4 * double(x.x) - 0.3 * double(x.y); }

struct medium {
  float t0;
  std::vector<medium_piece> pieces;
};

// E[L̂] = T·L_b + A ∫ σ_s e^{-τ} b(x(t)) dt, in closed form: b is linear in t along the ray,
// and over a piece of length ℓ, ∫_0^ℓ σ e^{-σs} ds = 1 - e^{-σℓ} and
// ∫_0^ℓ σ s e^{-σs} ds = (1 - e^{-σℓ}(1 + σℓ))/σ.
glm::dvec3 exact_segment(const medium& m, const glm::vec3& o, const glm::vec3& d,
                         const glm::dvec3& A, const glm::dvec3& behind) {
  const double b0 = spatial(o), b1 = 0.4 * double(d.x) - 0.3 * double(d.y);  // b(x(t)) = b0 + b1 t
  double tau = 0.0, t = m.t0, integral = 0.0;
  for (const auto& p : m.pieces) {
    const double len = double(p.t_end) - t, sigma = double(p.sigma_t);
    if (sigma > 0.0) {
      const double e = std::exp(-sigma * len);
      integral += double(p.albedo) * std::exp(-tau) *
                  ((b0 + b1 * t) * (1.0 - e) + b1 * (1.0 - e * (1.0 + sigma * len)) / sigma);
    }
    tau += sigma * len;
    t = double(p.t_end);
  }
  return behind * std::exp(-tau) + A * integral;
}

using batch_stat = smc_test::batch_stat;

radiance_cache_config config(const aabb& bounds) {
  radiance_cache_config c;
  c.bounds = bounds;
  c.threshold = 32.0;
  c.max_depth = 4;
  return c;
}

// n segment estimates along random rays through the unit box's neighbourhood, the cache
// learning from the continuations' records (immediate), compared with the exact value. An
// anisotropic phase needs one direction for all rays (`dir`: A depends on ω_o = -d).
template <typename Strategy, typename Policy, typename Phase = isotropic_phase>
batch_stat run(const medium& m, const aabb& cache_bounds, const ray_cv_config& rc, Policy policy,
               int n, std::uint64_t seed, field_kind f = field_kind::smooth,
               const Phase& phase = Phase{}, const glm::vec3* dir = nullptr,
               bool phase_in_begin = true) {
  radiance_cache_config cfg = config(cache_bounds);
  cfg.harmonics = rc.phase_aware && rc.method == phase_method::harmonic;
  radiance_cache<glm::vec3> cache(cfg);
  const ray_estimator<Strategy> est(cache, rc);
  immediate_recorder<> rec(cache);
  const glm::dvec3 behind(0.3, 0.5, 0.7);
  const glm::dvec3 A = smc_test::exact_integral(f, phase, dir ? -*dir : glm::vec3(0, 0, 1));
  pcg32 rng(seed, 5);
  batch_stat stat(n);
  for (int i = 0; i < n; ++i) {
    // rays from a random point of a face of [-1.2, 1.2]^3 into the box
    const glm::vec3 o(-1.2f, 2.4f * rng.next_float() - 1.2f, 2.4f * rng.next_float() - 1.2f);
    const glm::vec3 d = dir ? *dir
                            : glm::normalize(glm::vec3(1.0f, 0.6f * rng.next_float() - 0.3f,
                                                       0.6f * rng.next_float() - 0.3f));
    const glm::vec2 u{rng.next_float(), rng.next_float()};
    const auto count = std::uint32_t(m.pieces.size());
    const auto seg = phase_in_begin
                         ? est.begin(o, d, m.t0, m.pieces.data(), count, policy, u, phase)
                         : est.begin(o, d, m.t0, m.pieces.data(), count, policy, u);
    glm::dvec3 v(seg.base(glm::vec3(behind)));
    for (std::uint32_t j = 0; j < seg.continuations; ++j) {
      const auto c =
          est.scatter(seg, j, phase, {rng.next_float(), rng.next_float(), rng.next_float()});
      // the traced radiance: the field at x_j scaled, with unit-mean noise (a deeper estimate)
      const glm::vec3 L = smc_test::field(f, c.direction()) * float(spatial(c.position())) *
                          (0.5f + rng.next_float());
      v += glm::dvec3(est.finish(c, L, rec));
    }
    stat.add(glm::dot(v - exact_segment(m, o, d, A, behind), kWeights));
  }
  return stat;
}

medium homogeneous() { return {0.0f, {{2.4f, 2.0f, 0.8f}}}; }
medium pieces() {  // voxel-run-like: thin and thick, albedos 0.3 … 1, an empty piece
  return {0.0f, {{0.3f, 0.5f, 1.0f}, {0.9f, 4.0f, 0.6f}, {1.1f, 0.0f, 0.9f}, {2.4f, 1.5f, 0.3f}}};
}

#define CHECK_UNBIASED(stat)                                     \
  do {                                                           \
    const auto& s_ = (stat);                                     \
    INFO("bias " << s_.mean() << " se " << s_.standard_error()); \
    CHECK(std::abs(s_.mean()) <= kBatchZ * s_.standard_error()); \
  } while (false)

}  // namespace

TEMPLATE_TEST_CASE("ray estimates are unbiased for homogeneous and piecewise media",
                   "[ray_estimator]", is0_cv0, is0_cv2, is1_cv0, is1_cv1, is1_cv2) {
  const aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  std::uint64_t seed = 100;
  for (const medium& m : {homogeneous(), pieces()}) {
    ray_cv_config knots;  // 4 knots
    ray_cv_config octree;
    octree.g_prime = ray_cv_config::g_prime_kind::octree;
    ray_cv_config coarse = octree;
    coarse.level = 1;
    for (const ray_cv_config& rc : {knots, octree, coarse}) {
      INFO(TestType::name() << " pieces " << m.pieces.size() << " control "
                            << (rc.g_prime == ray_cv_config::g_prime_kind::knots ? "knots"
                                                                                 : "octree")
                            << " level " << rc.level);
      CHECK_UNBIASED((run<TestType>(m, box, rc, residual_roulette{}, 40000, seed++)));
    }
  }
}

// The phase-aware control variates (product: in-scatter c_k·Φ(ω_o, ω_k), knots from
// phase-weighted leaf integrals; harmonic: Funk-Hecke at vertices and knots) with strong
// forward phases: unbiased for every strategy.
TEMPLATE_TEST_CASE("phase-aware ray estimates are unbiased at g = 0.6 and 0.9", "[ray_estimator]",
                   is0_cv0, is0_cv2, is1_cv0, is1_cv1, is1_cv2) {
  const aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  const henyey_greenstein hg(0.6f), sharp(0.9f);
  const glm::vec3 d = glm::normalize(glm::vec3(1.0f, 0.15f, -0.1f));
  std::uint64_t seed = 400;
  for (const phase_method method : {phase_method::product, phase_method::harmonic})
    for (const medium& m : {homogeneous(), pieces()}) {
      ray_cv_config rc;
      rc.phase_aware = true;
      rc.method = method;
      INFO(TestType::name() << " pieces " << m.pieces.size()
                            << (method == phase_method::harmonic ? " harmonic" : " product"));
      CHECK_UNBIASED((
          run<TestType>(m, box, rc, residual_roulette{}, 40000, seed++, field_kind::lobe, hg, &d)));
      // begin() without the phase (the isotropic phase's table or moments): still unbiased
      CHECK_UNBIASED((run<TestType>(m, box, rc, residual_roulette{}, 40000, seed++,
                                    field_kind::lobe, hg, &d, false)));
      if (method == phase_method::harmonic)
        CHECK_UNBIASED((run<TestType>(m, box, rc, residual_roulette{}, 40000, seed++,
                                      field_kind::lobe, sharp, &d)));
    }
}

TEST_CASE("ray estimates are unbiased when the cache's bounds differ from the medium's",
          "[ray_estimator]") {
  // The rays cross [-1.2, 1.2]^3 and beyond; the cache covers a smaller box (G' = 0 outside it
  // for the octree control, clamped knots for the knot control) or a larger one.
  const aabb smaller{glm::vec3(-0.5f), glm::vec3(0.5f)}, larger{glm::vec3(-3.0f), glm::vec3(3.0f)};
  std::uint64_t seed = 200;
  ray_cv_config octree;
  octree.g_prime = ray_cv_config::g_prime_kind::octree;
  for (const aabb& b : {smaller, larger})
    for (const ray_cv_config& rc : {ray_cv_config{}, octree}) {
      INFO("cache bounds " << b.upper.x << " control " << int(rc.g_prime));
      CHECK_UNBIASED((run<is1_cv2>(pieces(), b, rc, residual_roulette{}, 40000, seed++)));
    }
}

TEST_CASE("roulette and splitting keep ray estimates unbiased", "[ray_estimator]") {
  const aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  std::uint64_t seed = 300;
  for (float s : {0.3f, 1.0f, 2.5f, 8.0f}) {
    INFO("s = " << s);
    CHECK_UNBIASED((run<is1_cv2>(homogeneous(), box, ray_cv_config{}, fixed_splitting{s}, 30000,
                                 seed++, field_kind::lobe)));
  }
  // the weight window: roulette below it, splitting above it, s = k·W inside
  for (float beta : {0.05f, 1.0f, 6.0f}) {
    INFO("weight window, throughput " << beta);
    const weight_window w{beta, 1.5f, 0.5f, 2.0f};
    CHECK_UNBIASED(
        (run<is1_cv2>(pieces(), box, ray_cv_config{}, w, 30000, seed++, field_kind::lobe)));
  }
  // the efficiency policy: s from the learned moments (young leaves: s = W)
  efficiency_splitting e;
  e.pixel_variance = 0.05f;
  e.min_count = 8;
  CHECK_UNBIASED(
      (run<is1_cv2>(pieces(), box, ray_cv_config{}, e, 40000, seed++, field_kind::lobe)));
}

TEST_CASE("the weight window: each continuation leaves within the window", "[ray_estimator]") {
  // s = k·W·f(β): a continuation's throughput β·W/s is β/k inside, high/k above, low/k below
  struct segment {
    float scattering_weight;
  };
  const segment seg{0.8f};
  for (float beta : {0.01f, 0.3f, 0.5f, 1.0f, 2.0f, 7.0f, 1e6f}) {
    const weight_window w{beta, 2.0f, 0.5f, 2.0f};
    const float leaves = beta * seg.scattering_weight / w(seg);
    INFO("throughput " << beta << ": leaves at " << leaves);
    CHECK(std::abs(leaves - std::clamp(beta, 0.5f, 2.0f) / 2.0f) <= 1e-6f * leaves);
  }
  // the defaults are no window: s = k·W (residual_splitting), also for a NaN throughput
  CHECK(weight_window{123.0f, 3.0f}(seg) == residual_splitting{3.0f}(seg));
  CHECK(weight_window{std::numeric_limits<float>::quiet_NaN(), 3.0f, 0.5f, 2.0f}(seg) ==
        residual_splitting{3.0f}(seg));
}

TEST_CASE("a broken control variate integral is detected (the test can fail)", "[ray_estimator]") {
  // A policy cannot bias the estimate; a wrong ∫G' does: the segment's control scaled by 1.03.
  const aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  radiance_cache<glm::vec3> cache(config(box));
  const ray_estimator<is1_cv2> est(cache);
  immediate_recorder<> rec(cache);
  const isotropic_phase iso;
  const medium m = homogeneous();
  const glm::dvec3 A = smc_test::exact_integral(field_kind::smooth, iso, {0, 0, 1});
  pcg32 rng(400, 5);
  const int n = 40000;
  batch_stat stat(n);
  for (int i = 0; i < n; ++i) {
    const glm::vec3 o(-1.2f, 2.4f * rng.next_float() - 1.2f, 2.4f * rng.next_float() - 1.2f);
    const glm::vec3 d = glm::normalize(glm::vec3(1.0f, 0.2f, -0.1f));
    auto seg = est.begin(o, d, m.t0, m.pieces.data(), 1, residual_roulette{},
                         {rng.next_float(), rng.next_float()});
    seg.g_prime_integral = seg.g_prime_integral * 1.03f;
    glm::dvec3 v(seg.base(glm::vec3(0.3f, 0.5f, 0.7f)));
    for (std::uint32_t j = 0; j < seg.continuations; ++j) {
      const auto c =
          est.scatter(seg, j, iso, {rng.next_float(), rng.next_float(), rng.next_float()});
      const glm::vec3 L = smc_test::field(field_kind::smooth, c.direction()) *
                          float(spatial(c.position())) * (0.5f + rng.next_float());
      v += glm::dvec3(est.finish(c, L, rec));
    }
    stat.add(glm::dot(v - exact_segment(m, o, d, A, glm::dvec3(0.3, 0.5, 0.7)), kWeights));
  }
  CHECK(std::abs(stat.mean()) > kBatchZ * stat.standard_error());
}

TEST_CASE("continuations: stratified positions, fresh directions, one snapshot",
          "[ray_estimator]") {
  const aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  radiance_cache<glm::vec3> cache(config(box));
  const ray_estimator<is1_cv2> est(cache);
  const isotropic_phase iso;
  const glm::vec3 o(-1.0f, 0.1f, 0.2f), d(1.0f, 0.0f, 0.0f);
  const medium_piece piece{2.0f, 1.5f, 0.9f};
  const auto seg = est.begin(o, d, 0.0f, &piece, 1, fixed_splitting{5.0f}, {0.5f, 0.25f});
  REQUIRE(seg.continuations == 5);
  CHECK(seg.splitting == 5.0f);
  CHECK(seg.continuation_weight() == Approx(seg.scattering_weight / 5.0f));
  // u_j = (j + ξ)/n: one forced point per stratum of the CDF 1 - e^{-σt} normalised by W/α
  const double W = 0.9 * (1.0 - std::exp(-1.5 * 2.0));
  CHECK(seg.scattering_weight == Approx(W).epsilon(1e-5));
  for (std::uint32_t j = 0; j < seg.continuations; ++j) {
    const double u = (j + 0.25) / 5.0;
    const double t = -std::log1p(-u * W / 0.9) / 1.5;
    CHECK(seg.distance[j] == Approx(t).epsilon(1e-5));
    CHECK(glm::length(seg.position[j] - (o + float(t) * d)) <= 1e-5f);
  }
  // each continuation draws its own direction from its vertex's one view
  pcg32 rng(500, 5);
  std::vector<glm::vec3> dirs;
  for (std::uint32_t j = 0; j < seg.continuations; ++j) {
    const auto c = est.scatter(seg, j, iso, {rng.next_float(), rng.next_float(), rng.next_float()});
    CHECK(c.continuation_weight == seg.continuation_weight());
    CHECK(c.scatter.position == seg.position[j]);
    for (const auto& e : dirs) CHECK(glm::length(e - c.direction()) > 1e-4f);
    dirs.push_back(c.direction());
  }
  // roulette: s < 1 gives 0 or 1 continuation as u.x falls below s
  CHECK(est.begin(o, d, 0.0f, &piece, 1, fixed_splitting{0.4f}, {0.39f, 0.5f}).continuations == 1);
  CHECK(est.begin(o, d, 0.0f, &piece, 1, fixed_splitting{0.4f}, {0.41f, 0.5f}).continuations == 0);
  // nothing scatters (albedo 0): T·L_behind exactly, no continuation
  const medium_piece dark{2.0f, 1.5f, 0.0f};
  const auto s0 = est.begin(o, d, 0.0f, &dark, 1, fixed_splitting{3.0f}, {0.5f, 0.5f});
  CHECK(s0.continuations == 0);
  CHECK(s0.base(glm::vec3(1.0f)).x == Approx(std::exp(-3.0)).epsilon(1e-6));
}

TEST_CASE("the residual moment falls as the cache learns, and so does the efficient s",
          "[ray_estimator]") {
  // A smooth, noise-free field: the control variate gets better with every record, so the
  // leaves' residual second moments shrink and the efficiency policy asks for fewer
  // continuations (more roulette) where the cache has learned.
  const aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  radiance_cache<glm::vec3> cache(config(box));
  const ray_estimator<is1_cv2> est(cache);
  immediate_recorder<> rec(cache);
  const isotropic_phase iso;
  efficiency_splitting policy;
  policy.pixel_variance = 0.01f;
  policy.min_count = 16;
  policy.s_min = 1e-3f;
  pcg32 rng(600, 5);
  const medium_piece piece{2.0f, 2.0f, 0.9f};
  auto mean_s = [&](int n) {
    double m2 = 0.0, s = 0.0;
    for (int i = 0; i < n; ++i) {
      const glm::vec3 o(-1.0f, 1.8f * rng.next_float() - 0.9f, 1.8f * rng.next_float() - 0.9f);
      const auto seg = est.begin(o, {1, 0, 0}, 0.0f, &piece, 1, fixed_splitting{1.0f},
                                 {rng.next_float(), rng.next_float()});
      m2 += double(seg.predicted_m2) / n;
      s += double(policy.factor(seg.scattering_weight, seg.predicted_m2)) / n;
      for (std::uint32_t j = 0; j < seg.continuations; ++j) {
        const auto c =
            est.scatter(seg, j, iso, {rng.next_float(), rng.next_float(), rng.next_float()});
        est.finish(c, smc_test::field(field_kind::smooth, c.direction()), rec);
      }
    }
    return std::pair<double, double>(m2, s);
  };
  const auto early = mean_s(3000);
  for (int k = 0; k < 10; ++k) mean_s(3000);
  const auto late = mean_s(3000);
  INFO("early: M2 " << early.first << " s " << early.second << "; late: M2 " << late.first << " s "
                    << late.second);
  CHECK(late.first < 0.5 * early.first);
  CHECK(late.second < early.second);
  // a young segment keeps s = W whatever it predicts
  ray_segment<glm::vec3> young;
  young.scattering_weight = 0.7f;
  young.predicted_m2 = 100.0f;
  young.young = 3;
  CHECK(policy(young) == 0.7f);
}
