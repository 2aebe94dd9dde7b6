// The heterogeneous medium of the reference renderer (examples/render/medium.hpp): the voxel
// runs against a fine quadrature of σ, ratio tracking (z) and delta tracking (χ² of the
// collision distance) against the exact transmittance, NanoVDB files, and the sun's single
// scattering through every estimator against a quadrature.
#include "integrator.hpp"
#include "medium.hpp"
#include "scene_file.hpp"

#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <vector>

using namespace render;

namespace {

// A rough random medium of 13 × 7 × 9 voxels (not a multiple of the macro cells), a third
// of them empty, over the box [-1, 1] × [-0.5, 0.5] × [-1, 1].
voxel_medium random_medium(std::uint64_t seed) {
  const glm::ivec3 res{13, 7, 9};
  smc::pcg32 rng(seed, 7);
  std::vector<float> d(std::size_t(res.x * res.y * res.z));
  for (float& v : d) v = rng.next_float() < 0.33f ? 0.0f : rng.next_float();
  return voxel_medium({{-1.0f, -0.5f, -1.0f}, {1.0f, 0.5f, 1.0f}}, res, std::move(d), 4.0f);
}

// A ray through the box and its [t0, t1] inside it (from a point outside, aimed inside).
struct chord {
  ray r;
  float t0, t1;
};
chord random_chord(const voxel_medium& m, smc::pcg32& rng) {
  for (;;) {
    const glm::vec3 o =
        glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 6.0f - 3.0f;
    const glm::vec3 target =
        m.box().lower + glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) *
                            (m.box().upper - m.box().lower);
    const ray r{o, glm::normalize(target - o)};
    world w;
    w.box = m.box();
    float t0, t1;
    if (w.clip(r, t0, t1) && t1 - t0 > 1e-3f) return {r, t0, t1};
  }
}

// ∫σ over [a, b] by the midpoint rule on n steps (σ piecewise constant: error O(1/n)).
double quadrature_depth(const voxel_medium& m, const ray& r, float a, float b, int n) {
  double tau = 0.0;
  const double h = (double(b) - double(a)) / n;
  for (int i = 0; i < n; ++i) tau += m.sigma_at(r.o + float(a + (i + 0.5) * h) * r.d) * h;
  return tau;
}

// z of the mean of n draws of estimate() against exact.
template <typename Estimate>
double z_of_mean(int n, double exact, Estimate&& estimate) {
  double sum = 0.0, sum2 = 0.0;
  for (int i = 0; i < n; ++i) {
    const double v = estimate();
    sum += v;
    sum2 += v * v;
  }
  const double mean = sum / n, var = std::max(sum2 / n - mean * mean, 1e-12);
  return (mean - exact) / std::sqrt(var / n);
}

}  // namespace

TEST_CASE("voxel runs tile the segment with the voxels' sigma", "[medium]") {
  const voxel_medium m = random_medium(1);
  smc::pcg32 rng(2, 3);
  double worst = 0.0;
  for (int k = 0; k < 300; ++k) {
    const chord c = random_chord(m, rng);
    float last = c.t0;
    double tau = 0.0;
    bool contiguous = true, sigma_ok = true;
    m.for_each_run(c.r, c.t0, c.t1, [&](float a, float b, float s) {
      contiguous = contiguous && a == last && b > a;
      last = b;
      tau += double(s) * double(b - a);
      // σ at the run's midpoint (interior points of a run lie in voxels of its σ)
      sigma_ok = sigma_ok && m.sigma_at(c.r.o + 0.5f * (a + b) * c.r.d) == s;
      // run_at agrees inside the run (it looks 1e-4 of a voxel ahead: longer runs only)
      if (b - a > 1e-3f * 2.0f / 13.0f) {
        const auto local = m.run_at(c.r, 0.5f * (a + b), c.t1);
        sigma_ok = sigma_ok && local.sigma == s && local.t_end <= b + 1e-4f;
      }
    });
    INFO("chord " << k);
    CHECK(contiguous);
    CHECK(sigma_ok);
    CHECK(last == c.t1);
    const double q = quadrature_depth(m, c.r, c.t0, c.t1, 20000);
    smc_test::keep_worst(worst, std::abs(tau - q));
  }
  // the quadrature's error: ≤ 2 boundary steps per voxel crossed of σ ≤ 4, step ≤ 3.5/20000
  CHECK(worst <= 0.05);
}

TEST_CASE("ratio tracking is an unbiased transmittance estimate", "[medium]") {
  const voxel_medium m = random_medium(4);
  smc::pcg32 rng(5, 6);
  double worst = 0.0;
  for (int k = 0; k < 20; ++k) {
    const chord c = random_chord(m, rng);
    const double exact = m.exact_transmittance(c.r, c.t0, c.t1);
    const double z =
        z_of_mean(20000, exact, [&] { return m.ratio_transmittance(c.r, c.t0, c.t1, rng); });
    INFO("chord " << k << " exact " << exact << " z " << z);
    smc_test::keep_worst(worst, std::abs(z));
  }
  // 20 tests at 1e-8/20 two-sided
  CHECK(worst <= 6.5);
}

TEST_CASE("delta tracking draws distances with the exact free-flight distribution", "[medium]") {
  const voxel_medium m = random_medium(7);
  smc::pcg32 rng(8, 9);
  double worst_p = 1.0;
  for (int k = 0; k < 10; ++k) {
    const chord c = random_chord(m, rng);
    // bins: 16 equal parts of [t0, t1] and "no collision"; P(bin) = T(a) - T(b)
    const int bins = 16, n = 40000;
    std::vector<double> expected(bins + 1), observed(bins + 1, 0.0);
    const float h = (c.t1 - c.t0) / float(bins);
    for (int b = 0; b < bins; ++b) {
      const float a = c.t0 + float(b) * h;
      expected[std::size_t(b)] = n * (double(m.exact_transmittance(c.r, c.t0, a)) -
                                      double(m.exact_transmittance(c.r, c.t0, a + h)));
    }
    expected[bins] = n * double(m.exact_transmittance(c.r, c.t0, c.t1));
    for (int i = 0; i < n; ++i) {
      const float t = m.sample_collision(c.r, c.t0, c.t1, rng);
      if (!(t < c.t1)) {
        observed[bins] += 1.0;
      } else {
        REQUIRE(t >= c.t0);
        observed[std::size_t(std::min(bins - 1, int((t - c.t0) / h)))] += 1.0;
      }
    }
    const auto res = smc_test::chi2_test(observed, expected);
    INFO("chord " << k << " chi2 " << res.statistic << " dof " << res.dof);
    CHECK(res.impossible == 0);
    if (!(res.p_value >= worst_p)) worst_p = res.p_value;  // a NaN sticks and fails below
  }
  CHECK(worst_p >= smc_test::test_alpha / 10.0);
}

TEST_CASE("a bad density grid is refused", "[medium]") {
  const smc::aabb box{glm::vec3(-1.0f), glm::vec3(1.0f)};
  CHECK_THROWS_AS(voxel_medium(box, {2, 2, 2}, std::vector<float>(7, 1.0f), 1.0f),
                  std::invalid_argument);
  std::vector<float> d(8, 1.0f);
  d[3] = -0.5f;
  CHECK_THROWS_AS(voxel_medium(box, {2, 2, 2}, d, 1.0f), std::invalid_argument);
  d[3] = std::nanf("");
  CHECK_THROWS_AS(voxel_medium(box, {2, 2, 2}, d, 1.0f), std::invalid_argument);
  d[3] = 1.0f;
  CHECK_THROWS_AS(voxel_medium(box, {2, 2, 2}, d, std::numeric_limits<float>::infinity()),
                  std::invalid_argument);
  CHECK_NOTHROW(voxel_medium(box, {2, 2, 2}, d, 1.0f));
}

TEST_CASE("NanoVDB files round-trip and load as a scene's density", "[medium]") {
  voxel_data data;
  data.resolution = {5, 4, 3};
  for (int i = 0; i < 60; ++i) data.values.push_back(i % 7 == 0 ? 0.0f : 0.1f * float(i % 11));
  const std::string path = "test_medium_roundtrip.nvdb";
  write_nanovdb(path, "density", data);
  const voxel_data back = read_nanovdb(path, "density");
  CHECK(back.resolution == data.resolution);
  CHECK(back.values == data.values);
  CHECK(read_nanovdb(path, "").values == data.values);  // the first grid
  CHECK_THROWS_AS(read_nanovdb(path, "temperature"), std::runtime_error);
  CHECK_THROWS_AS(read_nanovdb("no_such_file.nvdb", ""), std::runtime_error);
  {
    std::ofstream bad("test_medium_corrupt.nvdb", std::ios::binary);
    bad << "not a NanoVDB file at all, but long enough to hold a header or two ...........";
  }
  CHECK_THROWS_AS(read_nanovdb("test_medium_corrupt.nvdb", ""), std::runtime_error);
  // as a scene file's medium (the file's path relative to the scene's directory)
  const world w = parse_scene(R"({
      "medium": { "box": { "min": [-1, -1, -1], "max": [1, 1, 1] }, "sigma_t": 2, "albedo": 0.5,
                  "density": { "nanovdb": "test_medium_roundtrip.nvdb", "grid": "density" } } })",
                              ".", "inline");
  REQUIRE(w.density);
  CHECK(w.density->resolution() == data.resolution);
  // voxel (1, 2, 0) holds value 11 % 11 → index 1 + 5·2 = 11: 0; voxel (2, 0, 0): 0.2·2
  CHECK(w.density->sigma_at_voxel({2, 0, 0}) == Approx(2.0f * 0.2f));
  CHECK(w.density->sigma_at_voxel({1, 2, 0}) == 0.0f);
  try {
    parse_scene(R"({ "medium": { "box": { "min": [-1, -1, -1], "max": [1, 1, 1] }, "sigma_t": 2,
                    "albedo": 0.5, "density": { "nanovdb": "test_medium_corrupt.nvdb" } } })",
                ".", "scene.json");
    FAIL("a corrupt file was accepted");
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    CHECK(msg.find("scene.json.medium.density") != std::string::npos);
    CHECK(msg.find("test_medium_corrupt.nvdb") != std::string::npos);
  }
  std::remove(path.c_str());
  std::remove("test_medium_corrupt.nvdb");
}

TEST_CASE("the cloud scene loads its procedural density and the sun", "[medium]") {
  const world w = load_scene("cloud");
  REQUIRE(w.density);
  CHECK(w.density->resolution() == glm::ivec3(64));
  CHECK(w.density->max_sigma() > 0.0f);
  CHECK(w.has_sun());
  CHECK(w.anisotropy == Approx(0.1f));
  CHECK(std::abs(glm::length(w.sun.direction) - 1.0f) < 1e-5f);
  // deterministic: the same seed gives the same voxels
  CHECK(procedural_cloud(16, 3) == procedural_cloud(16, 3));
  CHECK(procedural_cloud(16, 3) != procedural_cloud(16, 4));
}

// Single scattering of the sun (max_bounces 1, black background, plain MC, so that no
// control variate stands in for the cut paths): E·∫ σ_s(t) T(t) Φ(-d, ω_sun) T_sun(x(t)) dt
// along the ray, by quadrature on the exact transmittances; every estimator's mean matches
// it (z over many estimates per ray), in a voxel medium with g = 0.4.
TEST_CASE("single scattering of the sun matches a quadrature for every estimator", "[medium]") {
  world scene;
  scene.name = "sun-test";
  scene.albedo = 0.8f;
  scene.anisotropy = 0.4f;
  scene.top = scene.bottom = glm::vec3(0.0f);
  scene.sun.direction = glm::normalize(glm::vec3(0.3f, 0.9f, -0.3f));
  scene.sun.radiance = glm::vec3(2.0f);
  scene.density =
      std::make_shared<voxel_medium>(scene.box, glm::ivec3(16), procedural_cloud(16, 5), 4.0f);
  const voxel_medium& m = *scene.density;
  const medium_phase phase(scene.anisotropy);
  const camera cam(scene.camera, 8, 8);
  smc::radiance_cache_config cfg;
  cfg.bounds = scene.box;
  smc::radiance_cache<glm::vec3> cache(cfg);
  smc::pcg32 pick(11, 12);
  for (estimator_kind kind :
       {estimator_kind::free_flight, estimator_kind::ray_march, estimator_kind::ray_cv}) {
    integrator_settings set;
    set.kind = kind;
    set.max_bounces = 1;
    const integrator<smc::is0_cv0> integ(scene, cache, set);
    smc::immediate_recorder<> rec(cache);
    path_stats st;
    double worst = 0.0;
    for (int k = 0; k < 6; ++k) {
      const ray r = cam.generate(2 + int(pick.next_uint() % 4), 2 + int(pick.next_uint() % 4),
                                 pick.next_float(), pick.next_float());
      float t0, t1;
      REQUIRE(scene.clip(r, t0, t1));
      // the quadrature: per voxel run (σ constant, T(t) exact), 64 midpoint steps of the
      // continuous rest (the sun's transmittance)
      double exact = 0.0;
      const float f = phase.eval(-r.d, scene.sun.direction);
      m.for_each_run(r, t0, t1, [&](float a, float b, float sigma) {
        if (!(sigma > 0.0f)) return;
        const double Ta = m.exact_transmittance(r, t0, a), h = (double(b) - double(a)) / 64.0;
        for (int i = 0; i < 64; ++i) {
          const double dt = (i + 0.5) * h;
          const glm::vec3 x = r.o + float(a + dt) * r.d;
          const ray sun{x, scene.sun.direction};
          float s0, s1;
          const double Ts = scene.clip(sun, s0, s1) ? m.exact_transmittance(sun, s0, s1) : 1.0;
          exact += double(scene.albedo) * sigma * Ta * std::exp(-double(sigma) * dt) * f * Ts *
                   double(scene.sun.radiance.x) * h;
        }
      });
      smc::pcg32 rng(100 + std::uint64_t(k), 3);
      const int n = kind == estimator_kind::ray_march ? 4000 : 20000;
      const double z =
          z_of_mean(n, exact, [&] { return double(integ.radiance(r, rng, rec, st).x); });
      INFO(estimator_name(kind) << " ray " << k << " exact " << exact << " z " << z);
      CHECK(std::abs(z) <= 6.5);  // 18 tests at 1e-8/18; the quadrature's error is far below
      smc_test::keep_worst(worst, std::abs(z));
    }
    CHECK(worst == worst);
  }
}
