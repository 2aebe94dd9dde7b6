#include "smc/math.hpp"
#include "smc/random.hpp"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

using namespace smc;

namespace {
// Distance in units in the last place between two finite floats of one sign.
std::int64_t ulps(float a, float b) {
  std::int32_t ia, ib;
  std::memcpy(&ia, &a, sizeof a);
  std::memcpy(&ib, &b, sizeof b);
  const std::int64_t d = std::int64_t(ia) - std::int64_t(ib);
  return d < 0 ? -d : d;
}
}  // namespace

TEST_CASE("log1p_fast is within 4 ulp of log1p on (-1, 1]", "[math]") {
  pcg32 rng(3, 7);
  std::int64_t worst = 0;
  auto check = [&](float y) {
    const float exact = float(std::log1p(double(y)));
    if (exact == 0.0f) {
      worst = std::max<std::int64_t>(worst, log1p_fast(y) == 0.0f ? 0 : 1000);
      return;
    }
    worst = std::max(worst, ulps(log1p_fast(y), exact));
  };
  for (int n = 0; n < 1000000; ++n) {
    // uniform on (-1, 1] and log-uniform magnitudes down to 2^-60, both signs
    check(1.0f - 2.0f * rng.next_float());
    const float m = std::ldexp(1.0f + rng.next_float(), -int(rng.next_uint() % 60) - 1);
    check(rng.next_float() < 0.5f ? m : -m);
  }
  for (float y : {0.0f, 1.0f, -0.5f, -0.29289321f, 0.41421356f, -0.99999994f}) check(y);
  CHECK(worst <= 4);
}

TEST_CASE("atan2_turns is within 1e-7 turns of atan2 / 2 pi, in [0, 1)", "[math]") {
  pcg32 rng(8, 13);
  double worst = 0.0;
  bool in_range = true;
  auto check = [&](float y, float x) {
    const float s = atan2_turns(y, x);
    in_range = in_range && s >= 0.0f && s < 1.0f;
    if (x == 0.0f && y == 0.0f) return;  // the origin (a pole): 0, checked below
    double exact = std::atan2(double(y), double(x)) / 6.283185307179586476925;
    if (exact < 0.0) exact += 1.0;
    double e = std::abs(double(s) - exact);
    e = std::min(e, 1.0 - e);  // the seam: 0 and 1 are the same azimuth
    worst = e > worst || !(e == e) ? e : worst;
  };
  for (int n = 0; n < 1000000; ++n) {
    const float phi = 6.2831853f * rng.next_float();
    const float r = std::ldexp(1.0f, int(rng.next_uint() % 40) - 20);
    check(r * std::sin(phi), r * std::cos(phi));
  }
  // the axes, the diagonals, the reduction's threshold, signed zeros, subnormals, the largest
  // floats and magnitudes far apart
  const float tiny = std::numeric_limits<float>::denorm_min(),
              low = std::numeric_limits<float>::min(), big = std::numeric_limits<float>::max();
  for (float y :
       {0.0f, -0.0f, 1.0f, -1.0f, 0.41421356f, -0.41421356f, 1e-30f, tiny, -low, big, -big, 1e30f})
    for (float x : {0.0f, -0.0f, 1.0f, -1.0f, 0.41421356f, -1e-30f, -tiny, low, big, -big, 1e-30f})
      check(y, x);
  CHECK(in_range);
  CHECK(worst <= 1e-7);
  CHECK(atan2_turns(0.0f, 0.0f) == 0.0f);
  CHECK(atan2_turns(-0.0f, -0.0f) == 0.0f);
  CHECK(atan2_turns(0.0f, 1.0f) == 0.0f);
  CHECK(atan2_turns(1.0f, 0.0f) == 0.25f);
}
