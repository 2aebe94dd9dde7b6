// The vertex policy (vertex_policy.hpp): its reweighted moments estimate what each choice would
// give, its choice follows them (with hysteresis, young leaves keeping theirs), and estimates
// under it stay unbiased whatever it chooses and whenever it switches.
#include "smc/estimator.hpp"
#include "smc/random.hpp"
#include "smc/recorder.hpp"
#include "smc/vertex_policy.hpp"

#include "fields.hpp"
#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

using namespace smc;
using smc_test::field_kind;

namespace {

constexpr double kBatchZ = smc_test::batch_stat::z_threshold;

radiance_cache_config policy_config(double threshold = 32.0) {
  radiance_cache_config c;
  c.threshold = threshold;
  c.max_depth = 3;
  return c;
}

glm::vec3 next3(pcg32& rng) {
  const float a = rng.next_float(), b = rng.next_float();
  return {a, b, rng.next_float()};
}

// Moments with the given means (a, b, c per density: the lobe, the mixture and, if given, the
// blend; else the blend's are the mixture's, a tie the blend does not win).
policy_moments moments_of(const float m[][3], std::uint32_t count, int rows = 2) {
  policy_moments pm;
  policy_sample s;
  for (int i = 0; i < policy_densities; ++i)
    for (int j = 0; j < 3; ++j) s.term[i][j] = m[i < rows ? i : density_mixture][j];
  for (std::uint32_t k = 0; k < count; ++k) pm.add(s, 1u << 20);
  return pm;
}

}  // namespace

TEST_CASE("the policy's choice follows its moments", "[policy]") {
  vertex_policy_config cfg;
  cfg.hysteresis = 0.1f;
  cfg.min_count = 16;
  const vertex_choice start{};
  SECTION("a control variate that removes most of the variance: the cache, beta near 1") {
    // M1(β) = 10 - 18β + 9β²: β* = 1, M = 1; the lobe: M0 = 12 - 20β + 9β² ≥ 0.89
    const float m[2][3] = {{12.0f, -10.0f, 9.0f}, {10.0f, -9.0f, 9.0f}};
    const auto c = moments_of(m, 64).choose(start, cfg);
    CHECK(c.use == vertex_use::cache);
    CHECK(c.beta == 1.0f);
  }
  SECTION("beta* = -b/c, clamped into [0, 1]") {
    const float m[2][3] = {{12.0f, -3.0f, 9.0f}, {10.0f, -3.0f, 6.0f}};
    const auto pm = moments_of(m, 64);
    CHECK(pm.best_beta(1) == Approx(0.5));
    CHECK(pm.best_beta(0) == Approx(1.0 / 3.0));
    CHECK(pm.second_moment(1, 0.5) == Approx(10.0 - 3.0 + 1.5));
    const float neg[2][3] = {{1.0f, 2.0f, 1.0f}, {1.0f, 5.0f, 1.0f}};
    CHECK(moments_of(neg, 64).best_beta(1) == 0.0);
    const float big[2][3] = {{1.0f, -5.0f, 1.0f}, {1.0f, -5.0f, 1.0f}};
    CHECK(moments_of(big, 64).best_beta(0) == 1.0);
  }
  SECTION("a harmful control variate and a worse mixture: plain, the tie going to the cheaper") {
    // b ≥ 0: β* = 0 for both; moments 2 for plain and lobe sampling at β = 0, 2.5 the cache's
    const float m[2][3] = {{2.0f, 0.5f, 1.0f}, {2.5f, 0.5f, 1.0f}};
    const auto c = moments_of(m, 64).choose(start, cfg);
    CHECK(c.use == vertex_use::plain);
    CHECK(c.beta == 0.0f);
  }
  SECTION("the lobe's density with the control variate when it is the better one") {
    const float m[2][3] = {{4.0f, -1.9f, 1.0f}, {8.0f, -1.0f, 1.0f}};
    const auto c = moments_of(m, 64).choose(start, cfg);
    CHECK(c.use == vertex_use::lobe_sampling);
    CHECK(c.beta == 1.0f);
  }
  SECTION("young leaves and small gains keep the current choice") {
    const float m[2][3] = {{2.0f, 0.5f, 1.0f}, {2.0f, 0.5f, 1.0f}};
    CHECK(moments_of(m, 15).choose(start, cfg).use == vertex_use::cache);
    // the lobe at β* = 0.475: M0 = 1 - 0.9025 ≈ 0.097 against the cache's 1.2: 12 times lower
    const float lobe_better[2][3] = {{1.0f, -0.95f, 2.0f}, {1.2f, 0.0f, 1.0f}};
    CHECK(moments_of(lobe_better, 64).choose(start, cfg).use == vertex_use::lobe_sampling);
    // but 1.2 against 1.1: within a hysteresis of 0.1, kept; switched without one
    const float close[2][3] = {{1.1f, 0.0f, 1.0f}, {1.2f, 0.0f, 1.0f}};
    CHECK(moments_of(close, 64).choose(start, cfg).use == vertex_use::cache);
    cfg.hysteresis = 0.0f;
    CHECK(moments_of(close, 64).choose(start, cfg).use == vertex_use::plain);
    // and a plain leaf stays plain where the cache would be only a little better
    cfg.hysteresis = 0.1f;
    const vertex_choice plain{vertex_use::plain, 0.0f};
    const float same[2][3] = {{2.0f, 0.1f, 1.0f}, {2.0f, -0.2f, 1.0f}};
    CHECK(moments_of(same, 64).choose(plain, cfg).use == vertex_use::plain);
  }
  SECTION("uses switched off, and the policy disabled") {
    const float m[2][3] = {{2.0f, 0.5f, 1.0f}, {2.0f, 0.5f, 1.0f}};
    cfg.plain = false;
    cfg.lobe_sampling = false;
    const auto c = moments_of(m, 64).choose(start, cfg);
    CHECK(c.use == vertex_use::cache);
    CHECK(c.beta == 0.0f);  // the learned β alone
    cfg.enabled = false;
    const auto d = moments_of(m, 64).choose({vertex_use::plain, 0.0f}, cfg);
    CHECK(d.use == vertex_use::cache);
    CHECK(d.beta == 1.0f);
  }
  SECTION("the blend's larger mixture weight when it is the better density") {
    // the blend at β* = 0.9: M = 3 - 1.62 = 1.38 against the mixture's 4 and the lobe's 5
    const float m[3][3] = {{5.0f, 0.0f, 1.0f}, {5.0f, -1.0f, 1.0f}, {3.0f, -1.8f, 2.0f}};
    const auto c = moments_of(m, 64, 3).choose(start, cfg);
    CHECK(c.use == vertex_use::blend);
    CHECK(c.beta == Approx(0.9f));
    CHECK(c.samples_cache());
    CHECK(c.density() == density_blend);
    cfg.blend = 0.0f;  // no blend
    CHECK(moments_of(m, 64, 3).choose(start, cfg).use == vertex_use::cache);
    CHECK(policy_moments::allowed({vertex_use::blend, 0.5f}, cfg).use == vertex_use::cache);
  }
  SECTION("non-finite moments keep the current choice") {
    const float inf = std::numeric_limits<float>::infinity();
    const float m[2][3] = {{inf, 0.0f, 1.0f}, {inf, 0.0f, 1.0f}};
    CHECK(moments_of(m, 64).choose(start, cfg).use == vertex_use::cache);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const float n[2][3] = {{nan, 0.0f, 1.0f}, {nan, 0.0f, 1.0f}};
    CHECK(moments_of(n, 64).choose({vertex_use::plain, 0.0f}, cfg).use == vertex_use::plain);
  }
}

TEST_CASE("invalid policy settings are refused", "[policy]") {
  radiance_cache_config c = policy_config();
  c.policy.explore = 0.0f;
  CHECK_THROWS_AS(c.validate(), std::invalid_argument);
  c.policy.explore = 0.5f;
  c.policy.hysteresis = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(c.validate(), std::invalid_argument);
  c.policy.hysteresis = 0.1f;
  c.policy.blend = 1.0f;
  CHECK_THROWS_AS(c.validate(), std::invalid_argument);
  c.policy.blend = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(c.validate(), std::invalid_argument);
  c.policy.blend = 0.5f;
  c.policy.window = 0;
  CHECK_THROWS_AS(radiance_cache<glm::vec3>(c), std::invalid_argument);
}

// The reweighted terms of samples drawn from the strategy's mixture estimate the second moment
// about G each density would give if it were sampled itself (z-tests against direct estimates).
TEST_CASE("the reweighted moments estimate every choice's second moment", "[policy]") {
  const glm::vec3 x(0.1f, 0.2f, 0.3f);
  for (const float g : {0.0f, 0.5f}) {
    radiance_cache_config cfg = policy_config();
    cfg.policy.enabled = false;  // learn the leaf, then measure its fixed distribution
    radiance_cache<glm::vec3> cache(cfg);
    const henyey_greenstein hg(g);
    const glm::vec3 wo = glm::normalize(glm::vec3(0.3f, 0.5f, -0.6f));
    {
      const inscatter_estimator<is1_cv2> est(cache, 0.2f);
      immediate_recorder<> rec(cache);
      pcg32 rng(11, 3);
      for (int i = 0; i < 20000; ++i) {
        const auto s = est.begin(x, wo, hg, next3(rng));
        est.finish(s, smc_test::field(field_kind::lobe, s.direction()), rec);
      }
    }
    const inscatter_estimator<is1_cv2> est(cache, 0.2f);
    const auto d = est.distribution(x, wo, hg);
    const auto lobe = est.distribution(x, wo, hg).sample_lobe();
    const float eps_b = 0.5f;
    const auto blend = est.distribution(x, wo, hg).sample_with(eps_b);
    const int n = 400000;
    // the terms from mixture samples, and the direct second moments of each estimator
    const double betas[2] = {1.0, 0.4};
    double term[policy_densities][3] = {}, term2[policy_densities][3] = {};
    double direct[policy_densities][2] = {}, direct2[policy_densities][2] = {};  // [density][β]
    pcg32 rng(12, 4);
    for (int i = 0; i < n; ++i) {
      const auto r = d.sample(next3(rng));
      const glm::vec3 G = d.integral(), gv = d.control(r);
      const glm::vec3 f = smc_test::field(field_kind::lobe, r.direction) * d.factor(r.direction);
      policy_sample t;
      REQUIRE(
          policy_terms(f, G, gv, r.pdf, r.lobe_pdf, d.strategy_pdf(r), d.pdf_with(r, eps_b), t));
      for (int s = 0; s < policy_densities; ++s)
        for (int j = 0; j < 3; ++j) {
          term[s][j] += double(t.term[s][j]);
          term2[s][j] += double(t.term[s][j]) * double(t.term[s][j]);
        }
      for (int s = 0; s < policy_densities; ++s) {
        const auto& dist = s == density_mixture ? d : s == density_blend ? blend : lobe;
        const auto q = dist.sample(next3(rng));
        const glm::dvec3 fq(smc_test::field(field_kind::lobe, q.direction) *
                            dist.factor(q.direction));
        for (int b = 0; b < 2; ++b) {
          // Y - G
          const glm::dvec3 y = (betas[b] - 1.0) * glm::dvec3(dist.integral()) +
                               (fq - betas[b] * glm::dvec3(dist.control(q))) / double(q.pdf);
          const double m2 = glm::dot(y * y, glm::dvec3(1.0 / 3.0));
          direct[s][b] += m2;
          direct2[s][b] += m2 * m2;
        }
      }
    }
    const double count = n;
    auto mean_se = [count](double sum, double sum2) {
      const double m = sum / count;
      return std::pair<double, double>{m, std::sqrt(std::max(sum2 / count - m * m, 0.0) / count)};
    };
    for (int s = 0; s < policy_densities; ++s)
      for (int b = 0; b < 2; ++b) {
        // M_s(β) = a + 2βb + β²c from the means of the terms; its standard error bounded by
        // the terms' (|β| ≤ 1)
        double m[3], se = 0.0;
        for (int j = 0; j < 3; ++j) {
          const auto ms = mean_se(term[s][j], term2[s][j]);
          m[j] = ms.first;
          se += (j == 1 ? 2.0 : 1.0) * ms.second;
        }
        const double M = m[0] + 2.0 * betas[b] * m[1] + betas[b] * betas[b] * m[2];
        const auto ds = mean_se(direct[s][b], direct2[s][b]);
        INFO("g " << g << " density " << s << " (lobe, mixture, blend) beta " << betas[b]
                  << ": reweighted " << M << " +- " << se << ", direct " << ds.first << " +- "
                  << ds.second);
        CHECK(std::abs(M - ds.first) <= smc_test::z_threshold * (se + ds.second));
        CHECK(se < 0.1 * M);  // the test can fail
      }
  }
}

// Whatever the leaves choose, and while they switch, every estimate stays unbiased: immediate
// learning (the choice moves with every record) and staged, on noisy and noise-free radiance.
TEST_CASE("estimates under the policy are unbiased while it learns and switches", "[policy]") {
  const isotropic_phase iso;
  const henyey_greenstein hg(0.6f);
  for (const bool noisy : {false, true})
    for (const bool staged : {false, true}) {
      radiance_cache_config cfg = policy_config(16.0);
      cfg.policy.min_count = 32;
      cfg.policy.window = 256;
      cfg.policy.hysteresis = 0.0f;  // switch often
      radiance_cache<glm::vec3> cache(cfg);
      const inscatter_estimator<is1_cv2> est(cache, 0.2f);
      const field_kind f = field_kind::lobe;
      const glm::vec3 wo(0.0f, 0.0f, 1.0f);
      const glm::dvec3 exact_iso = smc_test::exact_integral(f, iso, wo);
      const glm::dvec3 exact_hg = smc_test::exact_integral(f, hg, wo);
      immediate_recorder<> imm(cache);
      std::vector<staged_recorder<glm::vec3>> buf(1);
      pcg32 rng(noisy ? 21 : 22, staged ? 5 : 6);
      const int n = 200000;
      smc_test::batch_stat stat(n);
      std::uint64_t uses[4] = {0, 0, 0, 0};
      for (int i = 0; i < n; ++i) {
        const bool aniso = i % 2 == 1;  // two lobes in the same leaves
        const glm::vec3 x =
            glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
        const auto s = aniso ? est.begin(x, wo, hg, next3(rng)) : est.begin(x, wo, iso, next3(rng));
        ++uses[int(s.use)];
        const float noise = noisy ? 4.0f * rng.next_float() - 1.0f : 1.0f;  // mean 1
        const glm::vec3 L = smc_test::field(f, s.direction()) * noise;
        glm::vec3 v;
        if (staged) {
          buf[0].begin_path(std::uint64_t(i));
          v = est.finish(s, L, buf[0]);
          if (i % 2000 == 1999) merge_stage(cache, buf);
        } else {
          v = est.finish(s, L, imm);
        }
        stat.add(glm::dot(glm::dvec3(v) - (aniso ? exact_hg : exact_iso), glm::dvec3(1.0 / 3.0)));
      }
      INFO((noisy ? "noisy" : "noise-free")
           << (staged ? ", staged" : ", immediate") << ": bias " << stat.mean() << " se "
           << stat.standard_error() << " uses " << uses[0] << "/" << uses[1] << "/" << uses[2]
           << "/" << uses[3]);
      CHECK(std::abs(stat.mean()) <= kBatchZ * stat.standard_error());
      CHECK(uses[0] + uses[1] + uses[2] + uses[3] == std::uint64_t(n));
      // the noise hides what the cache knows: a use other than the strategy's somewhere
      if (noisy) CHECK(uses[1] + uses[2] + uses[3] > 0);
    }
}

// Where the control variate is the wrong field the leaf lowers β or goes plain; where it is
// the right one it keeps the cache at β near 1.
TEST_CASE("the policy keeps a good control variate and drops a wrong one", "[policy]") {
  const isotropic_phase iso;
  const glm::vec3 x(0.2f, -0.3f, 0.4f), wo(0.0f, 0.0f, 1.0f);
  for (const bool wrong : {false, true}) {
    radiance_cache_config cfg = policy_config();
    cfg.policy.min_count = 64;
    radiance_cache<glm::vec3> cache(cfg);
    const inscatter_estimator<is1_cv2> est(cache, 0.2f);
    immediate_recorder<> rec(cache);
    pcg32 rng(31, wrong ? 1 : 2);
    // learn the lobe field without the policy's terms (records of no estimate)
    for (int i = 0; i < 20000; ++i) {
      const glm::vec3 w = st_to_direction({rng.next_float(), rng.next_float()});
      cache.record<is1_cv2::control_variate>(x, w, smc_test::field(field_kind::lobe, w));
    }
    // then estimate the lobe field (right) or its mirror image (wrong), recording
    for (int i = 0; i < 4000; ++i) {
      const auto s = est.begin(x, wo, iso, next3(rng));
      const glm::vec3 w = wrong ? -s.direction() : s.direction();
      est.finish(s, smc_test::field(field_kind::lobe, w), rec);
    }
    const vertex_choice c = cache.view(x).choice();
    INFO((wrong ? "wrong" : "right") << ": " << vertex_use_name(c.use) << " beta " << c.beta);
    if (wrong) {
      CHECK((c.use == vertex_use::plain || c.beta < 0.3f));
    } else {
      CHECK(c.use != vertex_use::plain);
      CHECK(c.beta > 0.8f);
    }
  }
}

TEST_CASE("a plain leaf reads nothing at most vertices, and its explorers record", "[policy]") {
  radiance_cache_config cfg = policy_config();
  cfg.policy.min_count = 1;
  cfg.policy.explore = 0.25f;
  radiance_cache<glm::vec3> cache(cfg);
  const glm::vec3 x(0.1f, 0.1f, 0.1f), wo(0.0f, 0.0f, 1.0f);
  const isotropic_phase iso;
  // terms of a harmful control variate (b > 0) and a mixture 2.5 times worse: plain
  policy_sample t{{{2.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}}};
  cache_record<glm::vec3> r{x, wo, glm::vec3(1.0f)};
  r.policy = t;
  REQUIRE(cache.record<is1_cv2::control_variate>(r));
  REQUIRE(cache.view(x).choice().use == vertex_use::plain);
  const inscatter_estimator<is1_cv2> est(cache);
  pcg32 rng(41, 1);
  int read = 0;
  const int n = 20000;
  smc_test::batch_stat stat(n);
  for (int i = 0; i < n; ++i) {
    const auto s = est.begin(x, wo, iso, next3(rng));
    CHECK(s.use == vertex_use::plain);
    CHECK(s.pdf == Approx(inv_four_pi));
    read += s.reads_cache();
    // the estimate is f/p whether it explores or not
    CHECK(est.value(s, glm::vec3(2.0f)).x == Approx(2.0f));
  }
  const double share = double(read) / n;
  INFO("exploring share " << share);
  CHECK(std::abs(share - 0.25) <= 6.0 * std::sqrt(0.25 * 0.75 / n));
}

// A renderer that combines the cache's sample with a light sample by MIS reads g and G from the
// distribution (docs/embedding.md): under the policy they carry the leaf's β, so the
// combination stays unbiased at β < 1 and in a plain leaf (β = 0).
TEST_CASE("MIS with the distribution's g and G is unbiased under the policy", "[policy]") {
  const isotropic_phase iso;
  const glm::vec3 x(0.3f, 0.1f, -0.2f), wo(0.0f, 0.0f, 1.0f);
  const field_kind f = field_kind::lobe;
  const glm::dvec3 exact = smc_test::exact_integral(f, iso, wo);
  // terms that make the leaf choose β = 0.5 at the mixture, or plain
  const policy_sample half{{{20.0f, -0.1f, 1.0f}, {2.0f, -0.5f, 1.0f}, {2.0f, -0.5f, 1.0f}}};
  const policy_sample harmful{{{2.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}}};
  for (const policy_sample* t : {&half, &harmful}) {
    radiance_cache_config cfg = policy_config();
    cfg.policy.min_count = 1;
    radiance_cache<glm::vec3> cache(cfg);
    pcg32 rng(51, t == &half ? 1 : 2);
    for (int i = 0; i < 20000; ++i) {  // learn the field, then set the leaf's choice
      const glm::vec3 w = st_to_direction({rng.next_float(), rng.next_float()});
      cache.record<is1_cv2::control_variate>(x, w, smc_test::field(f, w));
    }
    cache_record<glm::vec3> r{x, wo, glm::vec3(1.0f)};
    r.policy = *t;
    REQUIRE(cache.record<is1_cv2::control_variate>(r));
    const vertex_choice c = cache.view(x).choice();
    INFO(vertex_use_name(c.use) << " beta " << c.beta);
    if (t == &half) {
      REQUIRE(c.use == vertex_use::cache);
      REQUIRE(c.beta == Approx(0.5f));
    } else {
      REQUIRE(c.use == vertex_use::plain);
    }
    const inscatter_estimator<is1_cv2> est(cache, 0.2f);
    // a "light" sampler: the cosine lobe about +z
    const cosine_lobe light{glm::vec3(0.0f, 0.0f, 1.0f)};
    const int n = 200000;
    smc_test::batch_stat stat(n);
    for (int i = 0; i < n; ++i) {
      const auto d = est.distribution(x, wo, iso);
      REQUIRE(d.control_weight() == (c.use == vertex_use::plain ? 0.0f : c.beta));
      const auto s = est.begin(x, d, next3(rng));
      const glm::vec3 Lc = smc_test::field(f, s.direction());
      const phase_sample ls = light.sample(wo, {rng.next_float(), rng.next_float()});
      const glm::vec3 wl = ls.direction;
      const float pl_l = ls.pdf, pl_c = light.pdf(wo, s.direction()), pc_l = d.pdf(wl);
      const glm::vec3 rc = (Lc * s.factor - s.g) / s.pdf;
      const glm::vec3 rl = pl_l > 0.0f
                               ? (smc_test::field(f, wl) * d.factor(wl) - d.control(wl)) / pl_l
                               : glm::vec3(0.0f);
      const glm::vec3 Li =
          d.integral() + rc * (s.pdf / (s.pdf + pl_c)) + rl * (pl_l / (pc_l + pl_l));
      stat.add(glm::dot(glm::dvec3(Li) - exact, glm::dvec3(1.0 / 3.0)));
    }
    INFO("bias " << stat.mean() << " se " << stat.standard_error());
    CHECK(std::abs(stat.mean()) <= kBatchZ * stat.standard_error());
  }
}

TEST_CASE(
    "bad policy terms are ignored, settings can be replaced, and a distribution the policy "
    "did not make is the strategy's",
    "[policy]") {
  SECTION("non-finite or overflowing terms leave the means as they were") {
    policy_moments m;
    const float inf = std::numeric_limits<float>::infinity();
    const float big = std::numeric_limits<float>::max();
    m.add(policy_sample{{{1.0f, 0.0f, 1.0f}, {1.0f, 0.0f, 1.0f}, {1.0f, 0.0f, 1.0f}}}, 8);
    m.add(policy_sample{{{inf, 0.0f, 1.0f}, {1.0f, 0.0f, 1.0f}, {1.0f, 0.0f, 1.0f}}}, 8);
    m.add(policy_sample{{{1.0f, -big, 1.0f}, {1.0f, big, 1.0f}, {1.0f, big, 1.0f}}}, 8);
    m.add(policy_sample{{{1.0f, big, 1.0f}, {1.0f, -big, 1.0f}, {1.0f, -big, 1.0f}}}, 8);
    CHECK(m.count() <= 3);
    for (int s = 0; s < policy_densities; ++s)
      for (int j = 0; j < 3; ++j) CHECK(std::isfinite(m.mean(s, j)));
    // a saturated count with the largest window stays finite
    policy_moments full;
    const float ok[3][3] = {{1.0f, 0.0f, 1.0f}, {1.0f, 0.0f, 1.0f}, {1.0f, 0.0f, 1.0f}};
    REQUIRE(full.assign(ok, std::numeric_limits<std::uint32_t>::max()));
    full.add(policy_sample{{{2.0f, 0.0f, 1.0f}, {2.0f, 0.0f, 1.0f}, {2.0f, 0.0f, 1.0f}}}, 1u << 30);
    CHECK(std::isfinite(full.mean(0, 0)));
    radiance_cache_config c = policy_config();
    c.policy.window = (1u << 30) + 1u;
    CHECK_THROWS_AS(c.validate(), std::invalid_argument);
  }
  SECTION("set_policy brings every leaf's choice within the new settings") {
    radiance_cache<glm::vec3> cache(policy_config());
    const glm::vec3 x(0.1f, 0.1f, 0.1f), wo(0.0f, 0.0f, 1.0f);
    cache_record<glm::vec3> r{x, wo, glm::vec3(1.0f)};
    r.policy = policy_sample{{{2.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}}};
    for (int i = 0; i < 200; ++i) REQUIRE(cache.record<is1_cv2::control_variate>(r));
    REQUIRE(cache.view(x).choice().use == vertex_use::plain);
    vertex_policy_config p = cache.config().policy;
    p.plain = false;
    cache.set_policy(p);
    CHECK(cache.view(x).choice().use == vertex_use::cache);
    p.enabled = false;
    cache.set_policy(p);
    CHECK(cache.view(x).choice().beta == 1.0f);
    p.explore = 2.0f;
    CHECK_THROWS_AS(cache.set_policy(p), std::invalid_argument);
  }
  SECTION("a hand-built distribution of a plain leaf samples and weighs as the strategy") {
    radiance_cache_config cfg = policy_config();
    cfg.policy.min_count = 1;
    radiance_cache<glm::vec3> cache(cfg);
    const glm::vec3 x(0.1f, 0.1f, 0.1f), wo(0.0f, 0.0f, 1.0f);
    cache_record<glm::vec3> r{x, wo, glm::vec3(1.0f)};
    r.policy = policy_sample{{{2.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}, {5.0f, 0.5f, 1.0f}}};
    REQUIRE(cache.record<is1_cv2::control_variate>(r));
    REQUIRE(cache.view(x).choice().use == vertex_use::plain);
    const isotropic_phase iso;
    const inscatter_estimator<is1_cv2> est(cache, 0.2f);
    const vertex_distribution<is1_cv2, glm::vec3, isotropic_phase> own(cache.view(x), iso, wo,
                                                                       0.2f);
    CHECK_FALSE(own.use().has_value());
    CHECK(est.distribution(x, wo, iso).use() == vertex_use::plain);
    pcg32 rng(61, 1);
    for (int i = 0; i < 1000; ++i) {
      const glm::vec3 u = next3(rng);
      const auto s = est.begin(x, own, u);
      CHECK(s.reads_cache());
      CHECK(s.pdf == own.pdf(s.direction()));
      CHECK_FALSE(s.policy.has_value());
    }
  }
}
