// Deep, high-albedo media (method.md, "Deep media: bounded weights"): the half-space scene
// against Chandrasekhar's closed form, plain MC and the defaults, no path cut, and the
// defaults' variance finite (the seed-to-seed spread of the image mean matches its reported
// standard error).
#include "chandrasekhar.hpp"
#include "integrator.hpp"
#include "renderer.hpp"
#include "scene_file.hpp"

#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <vector>

using namespace render;

namespace {

// The half-space seen at exit cosine mu through a 0.1° FOV (the closed form's μ varies by
// less than 1e-3 over the image).
world halfspace(float albedo, float mu) {
  world w = world::halfspace(albedo, mu);
  w.camera.fov_degrees = 0.1f;
  return w;
}

render_options options(const char* strategy, estimator_kind kind, std::uint64_t seed) {
  render_options o;
  o.width = o.height = 8;
  o.strategy = strategy;
  o.integrator.kind = kind;
  o.seed = seed;
  o.threads = 2;
  return o;
}

// The image mean and its standard error from the pass means (render_session::pass_means).
mean_estimate render_mean(const world& scene, const render_options& o, int spp) {
  render_session s(scene, o);
  for (int i = 0; i < spp; ++i) s.run_pass();
  return mean_of_passes(s.pass_means());
}

// |z| within 6 against the closed form (a correct renderer fails less than once in 10^8; a
// NaN fails).
void check_exact(const mean_estimate& m, double exact) {
  const double z = (m.mean - exact) / m.se;
  INFO("mean " << m.mean << " +- " << m.se << ", exact " << exact << ", z " << z);
  CHECK(std::abs(z) <= 6.0);
}

}  // namespace

TEST_CASE("Chandrasekhar's H function: tabulated values and its zeroth moment", "[halfspace]") {
  // conservative scattering (Chandrasekhar 1950, ch. V): H(1) = 2.90781 and the first moment
  // ∫_0^1 μ H dμ = 2/√3
  const chandrasekhar_h conservative(1.0);
  CHECK(std::abs(conservative(1.0) - 2.90781) <= 2e-5);
  double first = 0.0;
  for (int i = 0; i < 20000; ++i) {
    const double mu = (double(i) + 0.5) / 20000.0;
    first += mu * conservative(mu) / 20000.0;
  }
  CHECK(std::abs(first - 2.0 / std::sqrt(3.0)) <= 1e-5);
  for (double albedo : {0.5, 0.9, 0.99, 0.999}) {
    // ∫_0^1 H dμ = (2/α)(1 - √(1 - α))
    const chandrasekhar_h h(albedo);
    double moment = 0.0;
    const int n = 20000;
    for (int i = 0; i < n; ++i) moment += h((double(i) + 0.5) / n) / n;
    INFO("albedo " << albedo);
    CHECK(std::abs(moment - 2.0 / albedo * (1.0 - std::sqrt(1.0 - albedo))) <= 1e-6);
  }
  CHECK_THROWS_AS(chandrasekhar_h(1.5), std::invalid_argument);
}

TEST_CASE("halfspace: plain MC and the defaults agree with the closed form", "[halfspace]") {
  struct view_case {
    float albedo, mu;
  };
  std::uint64_t seed = 11;
  for (const view_case& c : {view_case{0.8f, 1.0f}, {0.95f, 0.5f}, {0.99f, 1.0f}}) {
    const world scene = halfspace(c.albedo, c.mu);
    const double exact = chandrasekhar_h(c.albedo).exit_radiance(c.mu);
    INFO("albedo " << c.albedo << ", mu " << c.mu);
    check_exact(render_mean(scene, options("mc", estimator_kind::free_flight, seed++), 1024),
                exact);
    check_exact(render_mean(scene, options("is1_cv2", estimator_kind::ray_cv, seed++), 128), exact);
  }
}

// At albedo 0.999 paths of more than 1000 scattering events carry 0.5 % of the exit radiance:
// with the former default cut (max_bounces 1000) this render was 8.8 standard errors low
// (z = -8.8); none is made now. Ray marching (plain) hands its paths to free flight after
// kMaxRecursion scattering events: it agrees too.
TEST_CASE("halfspace: no path is cut by default (albedo 0.999)", "[halfspace]") {
  const world scene = halfspace(0.999f, 1.0f);
  const double exact = chandrasekhar_h(0.999).exit_radiance(1.0);
  render_options o = options("mc", estimator_kind::free_flight, 5);
  o.width = o.height = 16;
  CHECK(integrator_settings{}.max_bounces == std::numeric_limits<int>::max());
  check_exact(render_mean(scene, o, 1024), exact);
  check_exact(render_mean(scene, options("mc", estimator_kind::ray_march, 6), 128), exact);
}

TEST_CASE("the weight window's bounds are checked", "[halfspace]") {
  const world scene = halfspace(0.99f, 1.0f);
  for (float low : {-1.0f, std::numeric_limits<float>::quiet_NaN(), 10.0f}) {
    render_options o = options("is1_cv2", estimator_kind::ray_cv, 1);
    o.integrator.window_low = low;
    CHECK_THROWS_AS(render_session(scene, o), std::invalid_argument);
  }
  render_options o = options("is1_cv2", estimator_kind::ray_cv, 1);
  o.integrator.window_high = 0.0f;
  CHECK_THROWS_AS(render_session(scene, o), std::invalid_argument);
}

namespace {

// Finite variance: over seeds, the image means spread as their reported standard errors say
// (a chi-square test of the seeds' z against the closed form, df = seeds), each |z| ≤ 6, and
// the variance per sample is within 16 times plain MC's. Both the defaults (free flight below
// the camera segment in so deep a medium) and ray-cv on every segment, whose weights only the
// weight window bounds: without it, at albedo 0.99, the standard errors reported were 2 to 130
// times plain MC's and the means of six seeds ranged from -8.6 to 7.1 around 0.75.
// (Two test cases, so that ctest runs them in parallel; not under ASan, CMakePresets.json.)
void check_finite_variance(float albedo, std::uint64_t seed) {
  const std::optional<estimator_kind> deeps[] = {std::nullopt, estimator_kind::ray_cv};
  const int seeds = 6, spp = 128;
  {
    const world scene = halfspace(albedo, 1.0f);
    const double exact = chandrasekhar_h(albedo).exit_radiance(1.0);
    const mean_estimate plain =
        render_mean(scene, options("mc", estimator_kind::free_flight, seed++), seeds * spp);
    for (const auto& deep : deeps) {
      double chi2 = 0.0, variance = 0.0;
      for (int k = 0; k < seeds; ++k) {
        render_options o = options("is1_cv2", estimator_kind::ray_cv, seed++);
        o.integrator.deep = deep;
        const mean_estimate m = render_mean(scene, o, spp);
        INFO("albedo " << albedo << (deep ? ", ray-cv below" : ", defaults") << ", seed " << k);
        check_exact(m, exact);
        chi2 += (m.mean - exact) * (m.mean - exact) / (m.se * m.se);
        variance += m.se * m.se / seeds;
      }
      INFO("albedo " << albedo << (deep ? ", ray-cv below" : ", defaults") << ": chi-square "
                     << chi2 << " over " << seeds << " seeds, variance per sample "
                     << variance / (seeds * plain.se * plain.se) << "x plain MC's");
      CHECK(smc_test::chi2_survival(chi2, seeds) >= smc_test::test_alpha);
      CHECK(variance <= 16.0 * seeds * plain.se * plain.se);
    }
  }
}

}  // namespace

TEST_CASE("halfspace: the variance is finite at albedo 0.99", "[halfspace]") {
  check_finite_variance(0.99f, 100);
}
TEST_CASE("halfspace: the variance is finite at albedo 0.999", "[halfspace]") {
  check_finite_variance(0.999f, 200);
}

// A render of the half-space at albedo 0.8 for `seconds`, with the pilot and the tuning window
// `o` asks for, and its exact value.
struct timed_halfspace {
  world scene = halfspace(0.8f, 1.0f);
  double exact = chandrasekhar_h(0.8f).exit_radiance(1.0);
  render_session session;
  explicit timed_halfspace(const render_options& o) : session(scene, o) {}
  void run(double seconds) {
    session.set_time_budget(seconds);
    while (session.seconds() < seconds) session.run_pass();
  }
};

// The pilot (renderer.hpp; docs/method.md, "The pilot"): whichever it keeps, the image after it
// holds none of its passes and stays unbiased.
TEST_CASE("halfspace: a render with a pilot is unbiased whichever it keeps", "[halfspace]") {
  render_options o = options("is1_cv2", estimator_kind::ray_cv, 17);
  o.pilot = 0.3;
  timed_halfspace h(o);
  h.run(2.0);
  const render_session& s = h.session;
  INFO("pilot: " << (s.pilot() == render_session::pilot_result::cache ? "cache" : "a rival")
                 << " ratio " << s.pilot_ratio() << ", image passes " << s.spp());
  CHECK(s.pilot() != render_session::pilot_result::none);
  CHECK(s.pilot_seconds() >= 0.6);
  CHECK(s.spp() == int(s.pass_means().size()));
  check_exact(mean_of_passes(s.pass_means()), h.exact);
}

// The tuning window (renderer.hpp; docs/method.md, "The tuning window"): its trial passes are
// not in the image, the candidate kept goes on recording, and the image stays unbiased.
TEST_CASE("halfspace: a render through the tuning window is unbiased", "[halfspace]") {
  render_options o = options("is1_cv2", estimator_kind::ray_cv, 23);
  o.pilot = 0.0;
  timed_halfspace h(o);
  const render_session& s = h.session;
  REQUIRE(s.retuned_candidates().size() == 2);  // camera split 2, ray-cv below
  h.run(2.0);
  INFO((s.retuned() ? "retuned" : "as configured") << ", image passes " << s.spp());
  CHECK(s.tuning_report().size() == 3);
  check_exact(mean_of_passes(s.pass_means()), h.exact);
}
