// Spectrum types: float, double, glm::dvec3, glm::vec4 and a user type that only provides what
// spectrum.hpp documents (+, -, * scalar and the traits) instantiate every estimator and stay
// unbiased while the cache learns.
#include "smc/random.hpp"
#include "smc/ray_estimator.hpp"
#include "smc/serialize.hpp"

#include "fields.hpp"
#include "statistics.hpp"

#include <catch2/catch.hpp>

#include <sstream>
#include <vector>

// A user spectrum: five channels in a plain struct, with exactly the documented operations;
// its exact sums are the same struct of doubles.
template <typename T>
struct bands {
  T v[5];
};
using five_band = bands<float>;
inline five_band operator+(const five_band& a, const five_band& b) {
  five_band r;
  for (int c = 0; c < 5; ++c) r.v[c] = a.v[c] + b.v[c];
  return r;
}
inline five_band operator-(const five_band& a, const five_band& b) {
  five_band r;
  for (int c = 0; c < 5; ++c) r.v[c] = a.v[c] - b.v[c];
  return r;
}
inline five_band operator*(const five_band& a, float s) {
  five_band r;
  for (int c = 0; c < 5; ++c) r.v[c] = a.v[c] * s;
  return r;
}
template <typename T>
struct smc::spectrum_traits<bands<T>> {
  using scalar = T;
  using wide = bands<double>;
  static constexpr int channels = 5;
  static bands<T> zero() { return bands<T>{{0, 0, 0, 0, 0}}; }
  static T get(const bands<T>& s, int c) { return s.v[c]; }
  static void set(bands<T>& s, int c, T x) { s.v[c] = x; }
};

using namespace smc;

namespace {

constexpr double kBatchZ = smc_test::batch_stat::z_threshold;

// The RGB test field spread over the spectrum's channels (channel c gets RGB channel c mod 3).
template <typename S>
S to_spectrum(const glm::vec3& rgb) {
  S s = spectrum_traits<S>::zero();
  for (int c = 0; c < channels_of<S>; ++c)
    spectrum_traits<S>::set(s, c, scalar_of<S>(rgb[c % 3] * (1.0f + 0.1f * float(c))));
  return s;
}
template <typename S>
double weighted(const S& s, const glm::dvec3& exact_rgb) {
  double sum = 0.0;
  for (int c = 0; c < channels_of<S>; ++c)
    sum += (c + 1.0) * (double(spectrum_traits<S>::get(s, c)) - exact_rgb[c % 3] * (1.0 + 0.1 * c));
  return sum;
}

template <typename S>
void check_inscatter_unbiased() {
  radiance_cache_config cfg;
  cfg.threshold = 32.0;
  cfg.max_depth = 3;
  radiance_cache<S> cache(cfg);
  const inscatter_estimator<is1_cv2, S> est(cache);
  immediate_recorder<S> rec(cache);
  const henyey_greenstein hg(0.3f);
  const glm::vec3 wo = glm::normalize(glm::vec3(0.2f, -0.6f, 0.5f));
  const glm::dvec3 exact = smc_test::exact_integral(smc_test::field_kind::smooth, hg, wo);
  pcg32 rng(900, 3);
  const int n = 60000;
  smc_test::batch_stat stat(n);
  for (int i = 0; i < n; ++i) {
    const glm::vec3 x =
        glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
    const auto s = est.begin(x, wo, hg, {rng.next_float(), rng.next_float(), rng.next_float()});
    const glm::vec3 L =
        smc_test::field(smc_test::field_kind::smooth, s.direction()) * (0.5f + rng.next_float());
    stat.add(weighted(est.finish(s, to_spectrum<S>(L), rec), exact));
  }
  INFO("channels " << channels_of<S> << ": bias " << stat.mean() << " se "
                   << stat.standard_error());
  CHECK(std::abs(stat.mean()) <= kBatchZ * stat.standard_error());
  CHECK(cache.stats().splits > 0);
}

// The other estimators and the staged path instantiate and give finite values.
template <typename S>
void check_instantiates() {
  radiance_cache_config cfg;
  cfg.threshold = 16.0;
  radiance_cache<S> cache(cfg);
  const step_estimator<is1_cv2, S> step(cache);
  const ray_estimator<is1_cv2, S> ray(cache);
  std::vector<staged_recorder<S>> staged(1);
  const isotropic_phase iso;
  pcg32 rng(901, 3);
  for (int i = 0; i < 2000; ++i) {
    staged[0].begin_path(std::uint64_t(i));
    const auto t =
        step.begin({0.1f, 0.2f, 0.3f}, {0, 1, 0}, 0.6f, 0.3f, iso,
                   {rng.next_float(), rng.next_float(), rng.next_float(), rng.next_float()});
    const S a = step.finish(t, to_spectrum<S>(glm::vec3(1.0f)), staged[0]);
    const auto seg = ray.begin({-1, 0, 0}, {1, 0, 0}, 0.0f, 2.0f, 1.0f, 0.8f, residual_roulette{},
                               {rng.next_float(), rng.next_float()});
    S b = seg.base(to_spectrum<S>(glm::vec3(0.5f)));
    for (std::uint32_t j = 0; j < seg.continuations; ++j) {
      const auto c =
          ray.scatter(seg, j, iso, {rng.next_float(), rng.next_float(), rng.next_float()});
      b = b + ray.finish(c, to_spectrum<S>(glm::vec3(0.7f)), staged[0]);
    }
    REQUIRE(is_finite(a));
    REQUIRE(is_finite(b));
    if (i % 100 == 99) merge_stage(cache, staged);
  }
  CHECK(cache.stats().records > 0);
  // save and load round-trip for the type
  std::stringstream io;
  save(cache, io);
  CHECK(load<S>(io).stats().records == cache.stats().records);
}

}  // namespace

TEMPLATE_TEST_CASE("every spectrum type is unbiased in the in-scatter estimator", "[spectrum]",
                   float, double, glm::dvec3, glm::vec4, five_band) {
  check_inscatter_unbiased<TestType>();
}

TEMPLATE_TEST_CASE("every spectrum type instantiates the step and ray estimators", "[spectrum]",
                   float, double, glm::dvec3, glm::vec4, five_band) {
  check_instantiates<TestType>();
}
