// The reference integrator on the testbed (docs/scenes.md): the sanity facts, unbiasedness
// of every estimator × strategy against a plain-MC reference, and reproducibility.
#include "integrator.hpp"
#include "renderer.hpp"
#include "scene_file.hpp"

#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <deque>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

using namespace render;

namespace {

const char* const kStrategies[] = {"mc", "is0_cv1", "is0_cv2", "is1_cv0", "is1_cv1", "is1_cv2"};
const estimator_kind kEstimators[] = {estimator_kind::free_flight, estimator_kind::ray_march,
                                      estimator_kind::ray_cv};

render_options small(const char* strategy, estimator_kind kind, std::uint64_t seed, int size = 16,
                     learning_mode learning = learning_mode::staged) {
  render_options o;
  o.learning = learning;
  o.width = o.height = size;
  o.strategy = strategy;
  o.integrator.kind = kind;
  o.cache.threshold = 32.0;  // refine within a small test render
  o.seed = seed;
  return o;
}

image render_spp(const world& scene, const render_options& o, int spp) {
  render_session s(scene, o);
  for (int i = 0; i < spp; ++i) s.run_pass();
  return s.mean();
}

// The analytic α = 0 value of one camera ray: L_b(ω)·exp(-σ_t · chord).
glm::vec3 chord_value(const world& scene, const ray& r) {
  float t0, t1;
  if (!scene.clip(r, t0, t1)) return scene.background(r.d);
  return scene.background(r.d) * std::exp(-scene.sigma_t * (t1 - t0));
}

// Mean and standard error of the image mean from `runs` independent seeds × `spp` passes:
// pass means are uncorrelated (martingale differences, see render_session::pass_means), so
// their spread estimates the variance of the overall mean with runs·spp - 1 degrees of
// freedom, pixel correlations through the cache included.
struct seed_study {
  double mean = 0.0, se = 0.0;
  int dof = 0;
};
// The pass means of `runs` renders of `spp` passes with options o, seeds seed0, seed0 + 1, ...
seed_study study(const world& scene, render_options o, int runs, int spp, std::uint64_t seed0) {
  std::vector<double> m;
  for (int r = 0; r < runs; ++r) {
    o.seed = seed0 + std::uint64_t(r);
    render_session s(scene, o);
    for (int i = 0; i < spp; ++i) s.run_pass();
    m.insert(m.end(), s.pass_means().begin(), s.pass_means().end());
  }
  const mean_estimate e = mean_of_passes(m);
  return {e.mean, e.se, int(m.size()) - 1};
}
seed_study study(const world& scene, const char* strategy, estimator_kind kind, int runs, int spp,
                 std::uint64_t seed0, learning_mode learning = learning_mode::staged,
                 bool nee = false, bool phase_aware = false,
                 estimator_kind deep = estimator_kind::ray_cv) {
  render_options o = small(strategy, kind, seed0, 16, learning);
  o.integrator.nee = nee;
  o.integrator.phase_aware = phase_aware;
  o.integrator.deep = deep;
  return study(scene, o, runs, spp, seed0);
}

// The check of every agreement test below: a t-test of the image mean against plain MC's.
void check_agrees(const seed_study& s, const seed_study& ref) {
  const double se = std::sqrt(s.se * s.se + ref.se * ref.se);
  INFO("mean " << s.mean << " ref " << ref.mean << " se " << se);
  CHECK(smc_test::student_t_two_sided((s.mean - ref.mean) / se, s.dof) >= smc_test::test_alpha);
}

// Bidirectional path tracing (no cache) against plain free-flight MC: the t-test on the image
// mean, with more passes than the cached strategies get (both are cheap), so that a bias of
// about 1 % of the mean is found (on the window scene, 3 % off the weights of every technique
// but s = 1 moved the mean 1.7 %: t = -3.9 at 16 + 8 runs of 512 passes, -7.8 at these counts).
void check_bdpt(const world& scene, std::uint64_t seed0, int runs = 8) {
  const seed_study ref = study(scene, "mc", estimator_kind::free_flight, 2 * runs, 1024, seed0);
  const seed_study s = study(scene, "mc", estimator_kind::bdpt, runs, 1024, seed0 + 100);
  INFO(scene.name << ": bdpt");
  check_agrees(s, ref);
}

}  // namespace

TEST_CASE("albedo 0: every estimate is the analytic chord formula", "[render]") {
  world scene;
  scene.albedo = 0.0f;
  const camera cam(view{}, 16, 16);
  for (estimator_kind kind : {estimator_kind::ray_march, estimator_kind::ray_cv}) {
    for (const char* strategy : kStrategies) {
      // per ray: the deterministic estimators give T·L_b exactly
      smc::radiance_cache_config cfg;
      cfg.bounds = scene.box;
      smc::radiance_cache<glm::vec3> cache(cfg);
      integrator_settings set;
      set.kind = kind;
      smc::pcg32 rng(1, 2);
      path_stats st;
      float worst = 0.0f;
      smc::dispatch_strategy(strategy, [&](auto s) {
        const integrator<decltype(s)> integ(scene, cache, set);
        smc::immediate_recorder<> rec(cache);
        for (int i = 0; i < 2000; ++i) {
          const ray r = cam.generate(int(rng.next_uint() % 16), int(rng.next_uint() % 16),
                                     rng.next_float(), rng.next_float());
          const glm::vec3 L = integ.radiance(r, rng, rec, st);
          smc_test::keep_worst(worst, glm::length(L - chord_value(scene, r)));
        }
      });
      INFO(estimator_name(kind) << " " << strategy);
      CHECK(worst <= 1e-5f);
    }
  }
  // free flight is a binary estimate (escape: L_b, else 0): per-pixel z-test against the
  // pixel's analytic value, integrated over the footprint on a 16 × 16 sub-pixel grid
  const int spp = 400;
  const image img = render_spp(scene, small("mc", estimator_kind::free_flight, 3), spp);
  double worst_z = 0.0;
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 16; ++x) {
      glm::dvec3 exact(0.0), second(0.0);
      for (int b = 0; b < 16; ++b)
        for (int a = 0; a < 16; ++a) {
          const ray r = cam.generate(x, y, (float(a) + 0.5f) / 16.0f, (float(b) + 0.5f) / 16.0f);
          float t0, t1;
          const double T =
              scene.clip(r, t0, t1) ? std::exp(-double(scene.sigma_t) * double(t1 - t0)) : 1.0;
          exact += glm::dvec3(scene.background(r.d)) * (T / 256.0);
          second +=
              glm::dvec3(scene.background(r.d)) * glm::dvec3(scene.background(r.d)) * (T / 256.0);
        }
      const double var = second.z - exact.z * exact.z;  // blue: the largest channel
      const double z = (double(img.at(x, y).z) - exact.z) / std::sqrt(std::max(var, 1e-12) / spp);
      smc_test::keep_worst(worst_z, std::abs(z));
    }
  // 256 pixels: per-pixel threshold at 1e-8/256 two-sided
  CHECK(worst_z <= 6.6);
}

TEST_CASE("albedo 1 with a constant background: energy is conserved", "[render]") {
  const glm::vec3 c(0.5f, 0.7f, 0.9f);
  const world scene = world::constant_background(1.0f, c);
  // plain MC with free flight and with marching: every pixel is exactly c (up to rounding)
  for (estimator_kind kind : {estimator_kind::free_flight, estimator_kind::ray_march}) {
    const image img = render_spp(scene, small("mc", kind, 5), 8);
    float worst = 0.0f;
    for (const auto& p : img.pixels) smc_test::keep_worst(worst, glm::length(p - c));
    INFO(estimator_name(kind));
    CHECK(worst <= 1e-4f);
  }
  // the others are exact in expectation only (learning transients: unvisited cells start at 0;
  // ray-cv: Russian roulette): z-test on the image mean over independent seeds, and a bound on
  // the worst pixel error at 16 spp, measured once (seed 7: at most 0.24 for free flight and
  // marching, 1.15 for ray-cv, whose roulette alone moves a pixel by up to c) with a margin
  for (estimator_kind kind : kEstimators)
    for (const char* strategy : kStrategies) {
      const seed_study s = study(scene, strategy, kind, 4, 32, 100);
      const double exact = (c.x + c.y + c.z) / 3.0;
      // float rounding of the image mean: 1e-6 (plain MC is exact up to it, with se ≈ 0)
      const double t = (s.mean - exact) / std::sqrt(s.se * s.se + 1e-12);
      INFO(estimator_name(kind) << " " << strategy << " mean " << s.mean << " se " << s.se);
      CHECK(smc_test::student_t_two_sided(t, s.dof) >= smc_test::test_alpha);
      const image img = render_spp(scene, small(strategy, kind, 7), 16);
      float worst = 0.0f;
      for (const auto& p : img.pixels)
        smc_test::keep_worst(worst, glm::length(p - c) / std::sqrt(3.0f));
      CHECK(worst <= (kind == estimator_kind::ray_cv ? 2.5f : 0.6f));
    }
}

TEST_CASE("every estimator x strategy is unbiased against the reference", "[render]") {
  world scene;
  scene.albedo = 0.8f;
  // reference: plain free-flight MC, many independent runs
  const seed_study ref = study(scene, "mc", estimator_kind::free_flight, 8, 128, 1000);
  for (learning_mode learning : {learning_mode::staged, learning_mode::immediate})
    for (estimator_kind kind : kEstimators)
      for (const char* strategy : kStrategies) {
        const seed_study s = study(scene, strategy, kind, 4, 48, 2000, learning);
        INFO(
            estimator_name(kind) << " " << strategy
                                 << (learning == learning_mode::staged ? " staged" : " immediate"));
        check_agrees(s, ref);
      }
  check_bdpt(scene, 2500);  // the background only: camera subpaths alone
}

TEST_CASE("one thread and a fixed seed give the same image twice", "[render]") {
  world scene;
  for (estimator_kind kind : kEstimators) {
    const image a = render_spp(scene, small("is1_cv2", kind, 42, 16, learning_mode::immediate), 8);
    const image b = render_spp(scene, small("is1_cv2", kind, 42, 16, learning_mode::immediate), 8);
    const image c = render_spp(scene, small("is1_cv2", kind, 43, 16, learning_mode::immediate), 8);
    bool same = true, differs = false;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) {
      same &= a.pixels[i] == b.pixels[i];
      differs |= a.pixels[i] != c.pixels[i];
    }
    CHECK(same);
    CHECK(differs);
  }
}

TEST_CASE("PFM files round-trip", "[render]") {
  image img(5, 3);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 5; ++x) img.at(x, y) = glm::vec3(float(x), float(y), -1.5f * float(x * y));
  const std::string path = "test_render_roundtrip.pfm";
  write_pfm(img, path);
  const image back = read_pfm(path);
  REQUIRE(back.width == 5);
  REQUIRE(back.height == 3);
  for (std::size_t i = 0; i < img.pixels.size(); ++i) CHECK(back.pixels[i] == img.pixels[i]);
  std::remove(path.c_str());
  CHECK_THROWS_AS(read_pfm("does-not-exist.pfm"), std::runtime_error);
}

TEST_CASE("staged learning: bit-identical images and caches for 1 and 2 threads", "[render]") {
  world scene;
  for (estimator_kind kind : kEstimators) {
    auto run = [&](int threads, int stage_spp) {
      render_options o = small("is1_cv2", kind, 5, 32);
      o.threads = threads;
      o.stage_spp = stage_spp;
      o.cache.threshold = 16.0;  // refine during the test
      auto s = std::make_unique<render_session>(scene, o);
      for (int i = 0; i < 12; ++i) s->run_pass();
      return s;
    };
    const auto one = run(1, 1), two = run(2, 1), again = run(2, 1), staged4 = run(2, 4);
    const image a = one->mean(), b = two->mean(), c = again->mean(), d = staged4->mean();
    bool ab = true, bc = true, ad = true;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) {
      ab &= a.pixels[i] == b.pixels[i];
      bc &= b.pixels[i] == c.pixels[i];
      ad &= a.pixels[i] == d.pixels[i];
    }
    INFO(estimator_name(kind));
    CHECK(ab);
    CHECK(bc);
    CHECK_FALSE(ad);  // a different stage size is a different (equally valid) estimator
    const auto sa = one->cache().stats(), sb = two->cache().stats();
    CHECK(sa.splits > 0);
    CHECK(sa.nodes == sb.nodes);
    CHECK(sa.cells == sb.cells);
    CHECK(sa.records == sb.records);
    CHECK(sa.bytes == sb.bytes);
    CHECK(one->stats().vertices == two->stats().vertices);
    CHECK(one->stats().max_weight == two->stats().max_weight);
    // the caches themselves: every leaf's mean, counters and PDF total agree
    bool same_cache = true;
    one->cache().tree().for_each_leaf(
        [&](std::uint32_t n, const smc::directional_cache<glm::vec3>& leaf) {
          const auto& other = two->cache().leaf(n);
          same_cache &= other.shape() == leaf.shape() && other.mean() == leaf.mean() &&
                        other.counter_sum() == leaf.counter_sum() &&
                        other.pdf_coefficients().total() == leaf.pdf_coefficients().total();
        });
    CHECK(same_cache);
  }
}

TEST_CASE("immediate learning refuses more than one thread", "[render]") {
  world scene;
  render_options o = small("is1_cv2", estimator_kind::free_flight, 1, 16, learning_mode::immediate);
  o.threads = 2;
  CHECK_THROWS_WITH(render_session(scene, o), Catch::Contains("single-threaded"));
}

TEST_CASE("a tiny memory budget stops refinement and the render stays unbiased", "[render]") {
  world scene;
  scene.albedo = 0.8f;
  const seed_study ref = study(scene, "mc", estimator_kind::free_flight, 8, 128, 1000);
  std::vector<double> m;
  std::size_t worst_bytes = 0;
  std::uint64_t refused = 0;
  const std::size_t budget = 48 * 1024;
  for (int r = 0; r < 4; ++r) {
    render_options o = small("is1_cv2", estimator_kind::ray_cv, 3000 + std::uint64_t(r));
    o.cache.threshold = 8.0;
    o.cache.memory_budget = budget;
    render_session s(scene, o);
    for (int i = 0; i < 48; ++i) s.run_pass();
    smc_test::keep_worst(worst_bytes, s.cache().stats().bytes);
    refused += s.cache().stats().refused_budget;
    m.insert(m.end(), s.pass_means().begin(), s.pass_means().end());
  }
  double mean = 0.0, var = 0.0;
  for (double v : m) mean += v / double(m.size());
  for (double v : m) var += (v - mean) * (v - mean);
  const double se = std::sqrt(var / (double(m.size()) * double(m.size() - 1)) + ref.se * ref.se);
  INFO("mean " << mean << " ref " << ref.mean << " se " << se << " bytes " << worst_bytes);
  CHECK(refused > 0);
  CHECK(worst_bytes <= budget);
  CHECK(smc_test::student_t_two_sided((mean - ref.mean) / se, double(m.size() - 1)) >=
        smc_test::test_alpha);
}

// ---- surfaces, emitters and scene files (the two-lights scene, docs/scenes.md) ----

TEST_CASE("two-lights: every estimator x strategy is unbiased against plain MC", "[render]") {
  const world scene = load_scene("two-lights");
  REQUIRE(scene.has_surfaces());
  REQUIRE(scene.surfaces->light_count() == 2);
  const seed_study ref = study(scene, "mc", estimator_kind::free_flight, 8, 256, 3000);
  for (estimator_kind kind : kEstimators)
    for (const char* strategy : kStrategies)
      for (bool nee : {false, true}) {
        if (nee && kind == estimator_kind::ray_march) continue;  // refused (free-flight, ray-cv)
        const seed_study s = study(scene, strategy, kind, 4, 64, 4000, learning_mode::staged, nee);
        INFO(estimator_name(kind) << " " << strategy << (nee ? " + NEE" : ""));
        check_agrees(s, ref);
      }
  // ray-cv on the camera segment, free flight below it (surface bounces included); passing a
  // trace pdf of 0 to the free-flight continuations (emission then counted twice) fails here
  for (const char* strategy : {"is0_cv2", "is1_cv2"}) {
    const seed_study s = study(scene, strategy, estimator_kind::ray_cv, 4, 64, 4500,
                               learning_mode::staged, true, false, estimator_kind::free_flight);
    INFO(strategy << " + NEE, free flight below the camera segment");
    check_agrees(s, ref);
  }
  check_bdpt(scene, 4500);
}

// The cloud (docs/scenes.md): voxel densities (delta tracking, ratio-tracked sun rays, voxel
// runs for ray-cv, local steps for ray-march), HG g = 0.1 and the sun. Two test cases (each
// with its own reference) so that they run in parallel and each stays far from the timeout
// under the sanitizers.
struct cloud_unbiasedness {
  const world scene = load_scene("cloud");
  const seed_study ref = study(scene, "mc", estimator_kind::free_flight, 8, 256, 5000);
  void check(const char* strategy, estimator_kind kind, bool phase_aware,
             estimator_kind deep = estimator_kind::ray_cv) const {
    const seed_study s =
        study(scene, strategy, kind, 4, 64, 6000, learning_mode::staged, false, phase_aware, deep);
    INFO(estimator_name(kind) << " " << strategy << (phase_aware ? " phase-aware" : "") << " deep "
                              << estimator_name(deep));
    check_agrees(s, ref);
  }
};

TEST_CASE("cloud: every estimator x strategy is unbiased against plain MC", "[render]") {
  const cloud_unbiasedness c;
  REQUIRE(c.scene.density);
  for (estimator_kind kind : kEstimators)
    for (const char* strategy : kStrategies) c.check(strategy, kind, false);
}

TEST_CASE("cloud: the phase-aware and free-flight-below variants and bdpt are unbiased",
          "[render]") {
  const cloud_unbiasedness c;
  for (const char* strategy : {"is0_cv2", "is1_cv2"}) {
    c.check(strategy, estimator_kind::free_flight, true);
    c.check(strategy, estimator_kind::ray_cv, true);
    // the defaults in the cloud: phase-aware, free flight below the camera segment
    c.check(strategy, estimator_kind::ray_cv, true, estimator_kind::free_flight);
  }
  for (const char* strategy : {"mc", "is0_cv2", "is1_cv2"})
    c.check(strategy, estimator_kind::ray_cv, false, estimator_kind::free_flight);
  // free flight with the cache at the first vertex or two only, plain MC below; and ray-cv
  // with the cache at every free-flight vertex below (the default before cache_bounces)
  const struct {
    estimator_kind kind;
    int bounces;
    std::uint64_t seed;
  } limited[] = {{estimator_kind::free_flight, 1, 6210},
                 {estimator_kind::free_flight, 2, 6220},
                 {estimator_kind::ray_cv, 1 << 20, 6200}};
  for (const auto& l : limited) {
    render_options o = small("is1_cv2", l.kind, 0);
    o.integrator.deep = estimator_kind::free_flight;
    o.integrator.cache_bounces = l.bounces;
    INFO(estimator_name(l.kind) << " is1_cv2, cache bounces " << l.bounces);
    check_agrees(study(c.scene, o, 4, 64, l.seed), c.ref);
  }
  check_bdpt(c.scene, 6500);  // the sun (camera subpaths) and voxel transmittance in joins
}

// The window (docs/scenes.md): a closed room, light only through thin coloured panes from an
// emitter outside the medium.
TEST_CASE("window: every estimator x strategy and bdpt are unbiased against plain MC", "[render]") {
  const world scene = load_scene("window");
  REQUIRE(scene.surfaces->pane_count() == 9);
  REQUIRE(scene.surfaces->light_count() == 1);
  const seed_study ref = study(scene, "mc", estimator_kind::free_flight, 8, 256, 7000);
  for (estimator_kind kind : kEstimators)
    for (const char* strategy : kStrategies) {
      const seed_study s = study(scene, strategy, kind, 4, 64, 8000);
      INFO(estimator_name(kind) << " " << strategy);
      check_agrees(s, ref);
    }
  check_bdpt(scene, 8500, 16);
}

// The cloud's and the window's unbiasedness studies above are too long for the sanitizer
// builds (CMakePresets.json excludes them there); this runs the same configurations for a few
// passes at 8 × 8, so that ASan and UBSan still see every code path they take.
TEST_CASE("cloud and window: every configuration renders a finite image (sanitizer coverage)",
          "[render]") {
  // 8 passes: the cache refines (the deeper leaves' code runs too)
  auto check_finite = [](const world& scene, render_options o, const char* what) {
    o.width = o.height = 8;
    render_session s(scene, o);
    for (int i = 0; i < 8; ++i) s.run_pass();
    int bad = 0;
    for (const auto& p : s.mean().pixels) bad += int(!std::isfinite(p.x + p.y + p.z));
    INFO(scene.name << ": " << what << " " << estimator_name(o.integrator.kind) << " "
                    << o.strategy);
    CHECK(bad == 0);
    if (s.uses_cache()) CHECK(s.cache().stats().splits > 0);
  };
  for (const char* name : {"cloud", "window"}) {
    const world scene = load_scene(name);
    for (estimator_kind kind : kEstimators)
      for (const char* strategy : kStrategies) {
        render_options o = small(strategy, kind, 11);
        o.integrator.deep = estimator_kind::ray_cv;  // as in the studies
        check_finite(scene, o, "ray-cv below");
      }
    check_finite(scene, small("mc", estimator_kind::bdpt, 12), "");
  }
  const world cloud = load_scene("cloud");
  for (const char* strategy : {"mc", "is0_cv2", "is1_cv2"})
    for (estimator_kind kind : {estimator_kind::free_flight, estimator_kind::ray_cv}) {
      render_options o = small(strategy, kind, 13);
      check_finite(cloud, o, "defaults");
      o.integrator.phase_aware = true;
      check_finite(cloud, o, "phase-aware");
      o.integrator.deep = estimator_kind::ray_cv;
      check_finite(cloud, o, "phase-aware, ray-cv below");
      o.integrator.phase_aware = false;
      o.integrator.deep = estimator_kind::free_flight;
      o.integrator.cache_bounces = kind == estimator_kind::ray_cv ? 1 << 20 : 2;
      check_finite(cloud, o, "free flight below, cache limited");
    }
}

// The phase-aware control variates and product sampling: unset, on iff the medium's phase
// function is anisotropic; an explicit choice is kept.
TEST_CASE("phase-aware by default in anisotropic media only", "[render]") {
  const world cloud = load_scene("cloud"), testbed;
  REQUIRE(cloud.anisotropy != 0.0f);
  REQUIRE(testbed.anisotropy == 0.0f);
  smc::radiance_cache_config cfg;
  cfg.bounds = cloud.box;
  const smc::radiance_cache<glm::vec3> cache(cfg);
  integrator_settings s;
  CHECK(*integrator<smc::is1_cv2>(cloud, cache, s).settings().phase_aware);
  CHECK_FALSE(*integrator<smc::is1_cv2>(testbed, cache, s).settings().phase_aware);
  s.phase_aware = false;
  CHECK_FALSE(*integrator<smc::is1_cv2>(cloud, cache, s).settings().phase_aware);
  s.phase_aware = true;
  CHECK(*integrator<smc::is1_cv2>(testbed, cache, s).settings().phase_aware);
}

// The deep estimator: unset, free flight below the camera segment in a voxel medium (at most
// one ray-cv segment per path), ray-cv below it in a homogeneous one; bad kinds refused.
TEST_CASE("ray-cv: free flight below the camera segment by default in a voxel medium only",
          "[render]") {
  auto options = [](std::optional<estimator_kind> deep) {
    render_options o = small("is1_cv2", estimator_kind::ray_cv, 3);
    o.integrator.deep = deep;
    return o;
  };
  auto segments_per_path = [&](const world& scene, std::optional<estimator_kind> deep) {
    render_session s(scene, options(deep));
    for (int i = 0; i < 4; ++i) s.run_pass();
    return double(s.stats().segments) / double(s.stats().paths);
  };
  const world cloud = load_scene("cloud"), testbed;
  CHECK(segments_per_path(cloud, std::nullopt) <= 1.0);
  CHECK(segments_per_path(cloud, estimator_kind::ray_cv) > 1.5);
  CHECK(segments_per_path(testbed, std::nullopt) > 1.5);
  for (estimator_kind bad : {estimator_kind::ray_march, estimator_kind::bdpt})
    CHECK_THROWS_AS(render_session(cloud, options(bad)), std::invalid_argument);
  render_options o = options(estimator_kind::free_flight);
  o.integrator.splitting = splitting_kind::efficiency;
  CHECK_THROWS_AS(render_session(cloud, o), std::invalid_argument);
}

// The cache bounces: unset, the cache is read and recorded on the camera segment only when free
// flight is below it (its forced points: at most max_continuations records per path), at every
// vertex otherwise; an explicit limit that ray-cv segments or ray-march steps cannot keep is
// refused.
TEST_CASE("ray-cv: the cache on the camera segment only by default under free flight", "[render]") {
  auto options = [](estimator_kind kind, std::optional<estimator_kind> deep,
                    std::optional<int> bounces) {
    render_options o = small("is1_cv2", kind, 3);
    o.integrator.deep = deep;
    o.integrator.cache_bounces = bounces;
    o.cache.policy.enabled = false;  // every cached vertex records
    return o;
  };
  auto records_per_path = [&](const world& scene, const render_options& o) {
    render_session s(scene, o);
    for (int i = 0; i < 4; ++i) s.run_pass();
    s.end_stage();
    return double(s.cache().stats().records) / double(s.stats().paths);
  };
  const world cloud = load_scene("cloud"), testbed;
  const double camera_only =
      records_per_path(cloud, options(estimator_kind::ray_cv, {}, std::nullopt));
  const double everywhere = records_per_path(cloud, options(estimator_kind::ray_cv, {}, 1 << 20));
  INFO("records per path: default " << camera_only << ", every vertex " << everywhere);
  CHECK(camera_only > 0.5);
  CHECK(camera_only <= double(smc::ray_segment<glm::vec3>::max_continuations));
  CHECK(everywhere > 1.5 * camera_only);
  // free flight: one cached vertex per path at most with a limit of 1
  CHECK(records_per_path(cloud, options(estimator_kind::free_flight, {}, 1)) <= 1.0);
  CHECK(records_per_path(cloud, options(estimator_kind::free_flight, {}, std::nullopt)) > 1.5);
  CHECK(records_per_path(testbed, options(estimator_kind::ray_cv, {}, std::nullopt)) > 1.5);
  // the rule itself: 1 only under a ray-cv camera segment with free flight below
  using integ = render::integrator<smc::is1_cv2>;
  integrator_settings set;
  set.deep = estimator_kind::free_flight;
  CHECK(integ::auto_cache_bounces(set) == 1);
  set.deep = estimator_kind::ray_cv;
  CHECK(integ::auto_cache_bounces(set) == std::numeric_limits<int>::max());
  set.kind = estimator_kind::free_flight;
  CHECK(integ::auto_cache_bounces(set) == std::numeric_limits<int>::max());
  CHECK_THROWS_AS(render_session(cloud, options(estimator_kind::ray_cv, estimator_kind::ray_cv, 1)),
                  std::invalid_argument);
  CHECK_THROWS_AS(render_session(cloud, options(estimator_kind::ray_march, {}, 1)),
                  std::invalid_argument);
  CHECK_THROWS_AS(render_session(cloud, options(estimator_kind::free_flight, {}, -1)),
                  std::invalid_argument);
}

TEST_CASE("bdpt refuses a cache strategy", "[render]") {
  const world scene = load_scene("window");
  CHECK_THROWS_AS(render_session(scene, small("is1_cv2", estimator_kind::bdpt, 1)),
                  std::invalid_argument);
}

TEST_CASE("an emitter seen through two panes is its emission times their transmittances",
          "[render]") {
  // the medium far off the view: every estimator (and bdpt's s = 0 technique, weight 1 for a
  // directly seen light) returns τ_1·τ_2·L_e exactly
  const world scene = parse_scene(R"({
      "camera": { "eye": [0, 0, 4], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov": 10 },
      "medium": { "box": { "min": [5, 5, 5], "max": [6, 6, 6] }, "sigma_t": 1, "albedo": 0.5 },
      "background": { "constant": [0, 0, 0] },
      "materials": { "light": { "emission": [2, 3, 4] },
                     "amber": { "transmittance": [0.9, 0.6, 0.2] } },
      "shapes": [
        { "type": "quad", "material": "light", "corner": [-2, -2, -1], "edge0": [4, 0, 0],
          "edge1": [0, 4, 0] },
        { "type": "quad", "material": "amber", "corner": [-2, -2, 1], "edge0": [4, 0, 0],
          "edge1": [0, 4, 0] },
        { "type": "window", "corner": [-2, -2, 2], "edge0": [4, 0, 0], "edge1": [0, 4, 0],
          "panes": [[[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]], [[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]]] } ] })",
                                  ".", "inline");
  const glm::vec3 expected = glm::vec3(2, 3, 4) * glm::vec3(0.9f, 0.6f, 0.2f) * 0.5f;
  for (estimator_kind kind : {estimator_kind::free_flight, estimator_kind::ray_march,
                              estimator_kind::ray_cv, estimator_kind::bdpt}) {
    const image img = render_spp(scene, small("mc", kind, 2, 8), 2);
    float worst = 0.0f;
    for (const auto& p : img.pixels) smc_test::keep_worst(worst, glm::length(p - expected));
    INFO(estimator_name(kind));
    CHECK(worst <= 1e-5f);
  }
}

TEST_CASE("two-lights: next-event estimation lowers plain MC's error", "[render]") {
  const world scene = load_scene("two-lights");
  const seed_study implicit = study(scene, "mc", estimator_kind::free_flight, 4, 128, 5000);
  const seed_study nee =
      study(scene, "mc", estimator_kind::free_flight, 4, 128, 5000, learning_mode::staged, true);
  INFO("implicit " << implicit.mean << " +- " << implicit.se << ", NEE " << nee.mean << " +- "
                   << nee.se);
  CHECK(nee.se < 0.7 * implicit.se);
}

TEST_CASE("ray-march refuses next-event estimation", "[render]") {
  const world scene = load_scene("two-lights");
  render_options o = small("is1_cv2", estimator_kind::ray_march, 1);
  o.integrator.nee = true;
  CHECK_THROWS_AS(render_session(scene, o), std::invalid_argument);
}

TEST_CASE("a scene file describing the testbed renders the built-in testbed bit for bit",
          "[render]") {
  const world file = parse_scene(R"({
      "name": "testbed-as-file",
      "camera": { "eye": [0, 0, 4], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov": 40 },
      "medium": { "box": { "min": [-1, -1, -1], "max": [1, 1, 1] }, "sigma_t": 3, "albedo": 0.8 },
      "background": { "top": [1.0, 0.85, 0.6], "bottom": [0.1, 0.25, 0.6] } })",
                                 ".", "inline");
  CHECK_FALSE(file.has_surfaces());
  const world built_in;
  for (estimator_kind kind : kEstimators) {
    const image a = render_spp(file, small("is1_cv2", kind, 3), 4);
    const image b = render_spp(built_in, small("is1_cv2", kind, 3), 4);
    CHECK(a.pixels == b.pixels);
  }
}

TEST_CASE("scene files: every error names the file and the value", "[render]") {
  auto message = [](const std::string& json) {
    try {
      parse_scene(json, ".", "scene.json");
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string medium = R"("medium": { "box": { "min": [-1,-1,-1], "max": [1,1,1] },
                                 "sigma_t": 1, "albedo": 0.5 })";
  CHECK_THAT(message("{ " + medium + ", }"), Catch::Contains("scene.json"));  // not JSON
  CHECK_THAT(message("{ " + medium + ", \"shapez\": [] }"),
             Catch::Contains("unknown key 'shapez'"));
  CHECK_THAT(message("{ }"), Catch::Contains("missing 'medium'"));
  CHECK_THAT(message(R"({ "medium": { "box": { "min": [1,1,1], "max": [-1,-1,-1] },
                          "sigma_t": 1, "albedo": 0.5 } })"),
             Catch::Contains("scene.json.medium.box"));
  CHECK_THAT(message("{ " + medium + R"(, "materials": { "m": { "reflectance": [1.5, 0, 0] } } })"),
             Catch::Contains("reflectance must be in [0, 1)"));
  CHECK_THAT(message("{ " + medium +
                     R"(, "materials": { "m": {} }, "shapes": [ { "type": "mesh",
                         "material": "m", "file": "no-such-file.obj" } ] })"),
             Catch::Contains("no-such-file.obj"));
  CHECK_THAT(message("{ " + medium +
                     R"(, "shapes": [ { "type": "sphere", "material": "x", "centre": [0,0,0],
                         "radius": 0.1 } ] })"),
             Catch::Contains("scene.json.shapes[0]: unknown material 'x'"));
  CHECK_THAT(message("{ " + medium +
                     R"(, "materials": { "m": {} }, "shapes": [ { "type": "quad", "material": "m",
                         "corner": [0,0,0], "edge0": [1,0,0], "edge1": [2,0,0] } ] })"),
             Catch::Contains("non-empty"));
  // thin panes: outside the medium's interior, quads or windows only, filters only
  CHECK_THAT(message("{ " + medium +
                     R"(, "materials": { "p": { "transmittance": [0.5, 0.5, 0.5] } },
                         "shapes": [ { "type": "quad", "material": "p", "corner": [0,-1,-1],
                         "edge0": [0,2,0], "edge1": [0,0,2] } ] })"),
             Catch::Contains("a pane must lie on or beyond a face of the medium's box"));
  CHECK_THAT(message("{ " + medium +
                     R"(, "materials": { "p": { "transmittance": [0.5, 0.5, 0.5] } },
                         "shapes": [ { "type": "sphere", "material": "p", "centre": [3,0,0],
                         "radius": 0.5 } ] })"),
             Catch::Contains("a pane (transmittance) must be a quad or a window"));
  CHECK_THAT(message("{ " + medium +
                     R"(, "materials": { "p": { "transmittance": [0.5, 0.5, 0.5],
                         "reflectance": [0.5, 0.5, 0.5] } } })"),
             Catch::Contains("neither reflects nor emits"));
  CHECK_THAT(
      message("{ " + medium + R"(, "materials": { "p": { "transmittance": [1.5, 0.5, 0.5] } } })"),
      Catch::Contains("transmittance must be in [0, 1]"));
  CHECK_THAT(message("{ " + medium +
                     R"(, "shapes": [ { "type": "window", "corner": [-1,-1,-1], "edge0": [0,2,0],
                         "edge1": [0,0,2], "panes": [[[0.5,0.5,0.5]], []] } ] })"),
             Catch::Contains("shapes[0]: panes: every row must hold 1 colours"));
  CHECK_THAT(message("{ " + medium +
                     R"(, "shapes": [ { "type": "window", "corner": [-1,-1,-1], "edge0": [0,2,0],
                         "edge1": [0,0,2], "panes": [[[0.5,0.5,0.5], [0,0,0]]] } ] })"),
             Catch::Contains("shapes[0].panes[0][1]: a pane's transmittance must not be 0"));
  CHECK_THAT(message("{ " + medium +
                     R"(, "shapes": [ { "type": "window", "corner": [0,-1,-1], "edge0": [0,2,0],
                         "edge1": [0,0,2], "panes": [[[0.5,0.5,0.5]]] } ] })"),
             Catch::Contains("a window must lie on or beyond a face of the medium's box"));
  CHECK_THAT(message("{ " + medium + R"(, "camera": { "fov": "wide" } })"),
             Catch::Contains("fov must be a number"));
  CHECK_THROWS_WITH(load_scene("no-such-scene"), Catch::Contains("unknown scene"));
}

TEST_CASE("the bunny asset loads as its provenance describes", "[render]") {
  const world scene = load_scene("two-lights");
  // 3674 bunny triangles + 2 per quad (floor, wall, light); one sphere
  CHECK(scene.surfaces->triangle_count() == 3674 + 6);
  CHECK(scene.surfaces->sphere_count() == 1);
}

// The pilot (docs/method.md, "The pilot"): with a time budget a cached render first measures
// itself against plain MC and its estimator without the cache; where the cache is far less
// efficient (the product form at g = 0.9 without the vertex policy: ~200 times, docs/results.md)
// it goes on without it and records nothing more; where it is far more efficient (the test-bed) it
// keeps the cache. Without a budget, or with pilot = 0, there is none.
TEST_CASE("the pilot keeps the more efficient of the cache and plain MC", "[render]") {
  world testbed;
  std::deque<world> scenes;  // a session reads its scene while it lives
  auto run = [&](float g, bool product, double pilot) {
    world& scene = scenes.emplace_back(testbed);
    scene.anisotropy = g;
    scene.albedo = 0.5f;  // where the cache gains most early (docs/results.md, "Equal time")
    render_options o = small("is1_cv2", estimator_kind::ray_cv, 3, 32);
    o.threads = 2;
    o.pilot = pilot;
    o.tuning = false;
    if (product) {
      o.integrator.phase_method = smc::phase_method::product;
      o.cache.policy.enabled = false;
    }
    auto s = std::make_unique<render_session>(scene, o);
    s->set_time_budget(2.0);
    while (s->seconds() < 2.0 || s->spp() == 0) s->run_pass();
    return s;
  };
  const auto bad = run(0.9f, true, 0.3);
  INFO("product g 0.9: ratio " << bad->pilot_ratio());
  CHECK((bad->pilot() == render_session::pilot_result::plain ||
         bad->pilot() == render_session::pilot_result::uncached));
  CHECK_FALSE(bad->uses_cache());
  const auto records = bad->cache().stats().records;
  bad->run_pass();
  bad->end_stage();
  CHECK(bad->cache().stats().records == records);  // nothing recorded after the switch
  const auto good = run(0.0f, false, 0.3);
  INFO("isotropic: ratio " << good->pilot_ratio());
  WARN("pilot ratios: product g 0.9 " << bad->pilot_ratio() << ", isotropic "
                                      << good->pilot_ratio());
  CHECK(good->pilot() == render_session::pilot_result::cache);
  CHECK(good->uses_cache());
  CHECK(good->pilot_ratio() > 1.0);
  CHECK(good->spp() == int(good->pass_means().size()));
  const auto none = run(0.0f, false, 0.0);
  CHECK(none->pilot() == render_session::pilot_result::none);
  render_session plain(testbed, small("mc", estimator_kind::free_flight, 3, 16));
  plain.set_time_budget(1.0);
  plain.run_pass();
  CHECK(plain.pilot() == render_session::pilot_result::none);
  CHECK(plain.spp() == 1);
}

// The tuning window (docs/method.md, "The tuning window"): a timed render races the cache as
// configured against the other camera split, the other deep estimator and the efficiency
// splitting, the choices the settings leave automatic, in trial passes outside the image, and
// goes on (recording) with one of them. Choices the settings make are not raced.
TEST_CASE("the tuning window races the automatic choices and keeps one", "[render]") {
  world scene;
  scene.albedo = 0.5f;
  render_options o = small("is1_cv2", estimator_kind::ray_cv, 5, 16);
  o.pilot = 0.0;
  {
    render_session s(scene, o);
    const auto c = s.retuned_candidates();
    REQUIRE(c.size() == 3);
    CHECK(*c[0].settings.camera_split == 2.0f);  // the test-bed's rule gives 5
    CHECK(*c[1].settings.deep == estimator_kind::free_flight);
    CHECK(c[2].settings.splitting == splitting_kind::efficiency);
    s.set_time_budget(1.0);
    std::uint64_t records = 0;
    while (s.seconds() < 1.0) {
      s.run_pass();
      if (s.tuning_report().empty()) records = s.cache().stats().records;
      s.end_stage();
    }
    REQUIRE(s.tuning_report().size() == 4);
    for (const auto& e : s.tuning_report()) {
      INFO(e.label << ": efficiency " << e.efficiency << ", " << e.passes << " passes");
      CHECK(e.passes >= 4);
      CHECK(e.efficiency > 0.0);
    }
    WARN("tuning: " << (s.retuned() ? "retuned" : "as configured"));
    const integrator_settings& used = s.integrator_used();
    CHECK((!s.retuned() || *used.camera_split == 2.0f ||
           *used.deep == estimator_kind::free_flight ||
           used.splitting == splitting_kind::efficiency));
    CHECK(s.uses_cache());
    CHECK(s.cache().stats().records > records);  // the cache learns on after the window
    CHECK(s.spp() == int(s.pass_means().size()));
  }
  render_options fixed = o;
  fixed.integrator.camera_split = 5.0f;
  fixed.integrator.deep = estimator_kind::ray_cv;
  fixed.integrator.splitting = splitting_kind::roulette;
  CHECK(render_session(scene, fixed).retuned_candidates().empty());
  render_options asked = fixed;  // as settings.hpp's resolve() leaves them: the request kept
  asked.asked = o.integrator;
  CHECK(render_session(scene, asked).retuned_candidates().size() == 3);
  render_options off = o;
  off.tuning = false;
  render_session none(scene, off);
  none.set_time_budget(0.5);
  while (none.seconds() < 0.5) none.run_pass();
  CHECK(none.tuning_report().empty());
  CHECK_FALSE(none.retuned());
  render_options eff = o;
  eff.integrator.splitting = splitting_kind::efficiency;
  CHECK(render_session(scene, eff).retuned_candidates().empty());
}
