// The wavefront recipes of docs/embedding.md, written out as a wavefront renderer would (a
// forward loop that keeps each vertex's snapshot, then one learning walk back to front), give
// the same records, hence bit-identical caches, as the reference integrator's recursion on
// the test-bed, and the same pixel values (the forward accumulation of the affine form
// offset + weight·L, up to float rounding).
#include "integrator.hpp"
#include "renderer.hpp"

#include "cache_compare.hpp"

#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <vector>

using namespace render;

namespace {

smc::radiance_cache_config config(const world& scene) {
  smc::radiance_cache_config c;
  c.bounds = scene.box;
  c.threshold = 32.0;
  c.max_depth = 4;
  return c;
}

// Free flight (eq. 7), wavefront: the recipe "In-scatter vertices" of docs/embedding.md.
template <typename Recorder>
glm::vec3 free_flight_wavefront(const world& scene,
                                const smc::inscatter_estimator<smc::is1_cv2>& est, ray r,
                                smc::pcg32& rng, Recorder& rec,
                                std::vector<smc::vertex_sample<glm::vec3>>& path) {
  const smc::isotropic_phase phase;
  path.clear();
  glm::vec3 value(0.0f), beta(1.0f), end(0.0f);
  for (;;) {  // the forward loop: one kernel launch per bounce in a real wavefront renderer
    float t0, t1;
    if (!scene.clip(r, t0, t1)) {
      end = scene.background(r.d);
      break;
    }
    const float t = t0 - std::log1p(-rng.next_float()) / scene.sigma_t;
    if (!(t < t1)) {
      end = scene.background(r.d);
      break;
    }
    const glm::vec3 x = r.o + t * r.d;
    const auto q = est.begin(x, -r.d, phase, next3(rng));
    value += beta * scene.albedo * q.offset();  // + β·α·Ld with next-event estimation
    beta *= scene.albedo * q.weight();
    path.push_back(q);
    r = {x, q.direction()};
  }
  value += beta * end;
  // the learning walk, back to front: L_k, the radiance arriving at vertex k along ω_i, is
  // what the next vertex returns: α·(Ld + finish(q_{k+1}, L_{k+1})), or what the ray escaped to
  glm::vec3 L = end;
  for (std::size_t k = path.size(); k-- > 0;) L = scene.albedo * est.finish(path[k], L, rec);
  (void)L;  // = the recursive estimate; the forward value is the same up to rounding
  return value;
}

// The ray control variate, wavefront, with roulette (s ≤ 1, so a path is a chain): the recipe
// "Ray segments" of docs/embedding.md, the weight window's roulette half (below `low`) on the
// path's throughput.
template <typename Recorder>
glm::vec3 ray_cv_wavefront(const world& scene, const smc::ray_estimator<smc::is1_cv2>& est,
                           float low, ray r, smc::pcg32& rng, Recorder& rec,
                           std::vector<smc::ray_continuation<glm::vec3>>& path,
                           std::vector<glm::vec3>& bases, glm::vec3* walked) {
  const smc::isotropic_phase phase;
  path.clear();
  bases.clear();
  glm::vec3 value(0.0f), beta(1.0f);
  for (;;) {
    float t0, t1;
    if (!scene.clip(r, t0, t1)) {
      value += beta * scene.background(r.d);
      bases.push_back(scene.background(r.d));
      break;
    }
    const glm::vec2 u{rng.next_float(), rng.next_float()};
    const smc::weight_window roulette{beta.x, 1.0f, low};  // no splitting: s ≤ W
    const auto seg = est.begin(r.o, r.d, t0, t1, scene.sigma_t, scene.albedo, roulette, u);
    bases.push_back(seg.base(scene.background(r.d)));
    value += beta * bases.back();
    if (seg.continuations == 0) break;
    const auto c = est.scatter(seg, 0, phase, next3(rng));
    value += beta * c.offset();
    beta *= c.weight();
    path.push_back(c);
    r = {c.position(), c.direction()};
  }
  // the learning walk: L_k = base_k + finish(c_k, L_{k+1})
  glm::vec3 L = bases.back();
  for (std::size_t k = path.size(); k-- > 0;) L = bases[k] + est.finish(path[k], L, rec);
  *walked = L;
  return value;
}

}  // namespace

TEST_CASE("free flight: the wavefront recipe records exactly what the recursion does",
          "[wavefront]") {
  world scene;
  const camera cam(view{}, 16, 16);
  smc::radiance_cache<glm::vec3> a(config(scene)), b(config(scene));
  integrator_settings set;
  set.kind = estimator_kind::free_flight;
  set.roulette_depth = 1 << 30;  // the recipe weights by α at every collision, no roulette
  const integrator<smc::is1_cv2> recursive(scene, a, set);
  const smc::inscatter_estimator<smc::is1_cv2> est(b, set.defensive);
  smc::immediate_recorder<> ra(a), rb(b);
  std::vector<smc::vertex_sample<glm::vec3>> path;
  path_stats st;
  double worst = 0.0;
  for (int i = 0; i < 60000; ++i) {
    smc::pcg32 g1(std::uint64_t(i), 3), g2(std::uint64_t(i), 3);
    const ray r = cam.generate(i % 16, (i / 16) % 16, 0.5f, 0.5f);
    const glm::vec3 v1 = recursive.radiance(r, g1, ra, st);
    const glm::vec3 v2 = free_flight_wavefront(scene, est, r, g2, rb, path);
    smc_test::keep_worst(worst, double(glm::length(v1 - v2) / (1e-3f + glm::length(v1))));
  }
  CHECK(a.stats().splits > 0);
  CHECK(smc_test::same_cache(a, b));
  CHECK(worst <= 1e-4);
}

TEST_CASE("ray-cv: the wavefront recipe records exactly what the recursion does", "[wavefront]") {
  world scene;
  const camera cam(view{}, 16, 16);
  smc::radiance_cache<glm::vec3> a(config(scene)), b(config(scene));
  integrator_settings set;
  set.kind = estimator_kind::ray_cv;
  set.camera_split = 1.0f;  // roulette everywhere: every path is a chain
  set.window_high = std::numeric_limits<float>::infinity();
  const integrator<smc::is1_cv2> recursive(scene, a, set);
  const smc::ray_estimator<smc::is1_cv2> est(b, integrator<smc::is1_cv2>::ray_config(set));
  smc::immediate_recorder<> ra(a), rb(b);
  std::vector<smc::ray_continuation<glm::vec3>> path;
  std::vector<glm::vec3> bases;
  path_stats st;
  double worst = 0.0, worst_walk = 0.0;
  for (int i = 0; i < 60000; ++i) {
    smc::pcg32 g1(std::uint64_t(i), 3), g2(std::uint64_t(i), 3);
    const ray r = cam.generate(i % 16, (i / 16) % 16, 0.5f, 0.5f);
    const glm::vec3 v1 = recursive.radiance(r, g1, ra, st);
    glm::vec3 walked;
    const glm::vec3 v2 =
        ray_cv_wavefront(scene, est, set.window_low, r, g2, rb, path, bases, &walked);
    smc_test::keep_worst(worst, double(glm::length(v1 - v2) / (1e-3f + glm::length(v1))));
    smc_test::keep_worst(worst_walk, double(glm::length(v1 - walked)));
  }
  CHECK(a.stats().splits > 0);
  CHECK(smc_test::same_cache(a, b));
  CHECK(worst_walk == 0.0);  // the walk is the recursion's arithmetic, bit for bit
  CHECK(worst <= 1e-4);
}
