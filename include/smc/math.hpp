// Float functions of the hot path, inline and without a libm call (tests/test_math.cpp checks
// each against the double-precision function): log1p_fast, the inverse CDF of exponential
// distances (ray_estimator.hpp), branch-free, within 4 ulp of the correctly rounded result on
// (-1, 1]; atan2_turns, a direction's azimuth (direction.hpp).
//   log1p(y)   = n·ln 2 + 2·atanh(s), s = (m - 1)/(m + 1), 1 + y = 2^n·m, m ∈ [√½, √2)
//                (m - 1 is y itself when 1 + y ∈ [√½, √2), so tiny y keep full precision)
#pragma once

#include <cstdint>
#include <cstring>
#include <limits>

namespace smc {

// log(1 + y) for y ∈ (-1, 1] (a probability's complement: the inverse CDFs of exponential
// distances); within 4 ulp there. Branch-free, so loops over several values vectorise.
inline float log1p_fast(float y) {
  // 1 + y = 2^e·m with m ∈ [√½, √2); when 1 + y is in that range already, m - 1 = y exactly
  const float x = 1.0f + y;
  std::uint32_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  const std::uint32_t high = (bits & 0x007fffffu) > 0x003504f3u;  // mantissa > √2 - 1
  const auto e = std::int32_t((bits >> 23) & 0xffu) - 127 + std::int32_t(high);
  bits = (bits & 0x007fffffu) | (high ? 0x3f000000u : 0x3f800000u);  // m ∈ [√½, √2)
  float m;
  std::memcpy(&m, &bits, sizeof m);
  const bool direct = y > -0.29289321f && y < 0.41421356f;
  const float f = direct ? y : m - 1.0f;  // m - 1 is exact (Sterbenz)
  const float n = direct ? 0.0f : float(e);
  // log(1 + f) = 2·atanh(s), s = f/(2 + f) ∈ [-0.172, 0.172]
  const float s = f / (2.0f + f), s2 = s * s;
  float p = 1.0f / 11.0f;
  p = p * s2 + 1.0f / 9.0f;
  p = p * s2 + 1.0f / 7.0f;
  p = p * s2 + 1.0f / 5.0f;
  p = p * s2 + 1.0f / 3.0f;
  const float t = s * s2 * p;  // atanh(s) - s
  return n * 0.693145751953125f + (n * 1.42860682030941723212e-6f + (2.0f * s + 2.0f * t));
}

// The azimuth of (x, y) in turns, atan2(y, x)/2π wrapped into [0, 1) (direction.hpp's s), 0 at
// the origin: inline, no libm call. The ratio a = min/max of |x|, |y| ∈ [0, 1], reduced to
// [-tan π/8, tan π/8] around π/4 when above tan π/8, then an odd polynomial to a⁹ (Cephes'
// atanf coefficients, relative error about 2e-7), unfolded by octant. Within 1e-7 turns of the
// exact value (test_math).
inline float atan2_turns(float y, float x) {
  const float ax = x < 0.0f ? -x : x, ay = y < 0.0f ? -y : y;
  const float hi = ax > ay ? ax : ay, lo = ax > ay ? ay : ax;
  float a = hi > 0.0f ? lo / hi : 0.0f, base = 0.0f;
  if (a > 0.41421356237f) {
    a = (a - 1.0f) / (a + 1.0f);
    base = 0.78539816339f;
  }
  const float z = a * a;
  float p = 8.05374449538e-2f;
  p = p * z - 1.38776856032e-1f;
  p = p * z + 1.99777106478e-1f;
  p = p * z - 3.33329491539e-1f;
  float r = base + (a + a * z * p);      // atan(lo / hi) ∈ [0, π/4]
  if (ay > ax) r = 1.57079632679f - r;   // the octant above the diagonal
  if (x < 0.0f) r = 3.14159265359f - r;  // the left half-plane
  float turns = r * 0.15915494309f;      // / 2π, in [0, ½]
  if (y < 0.0f) turns = 1.0f - turns;    // the lower half-plane: (½, 1]
  return turns < 1.0f ? turns : 0.0f;    // the seam wraps to 0
}

}  // namespace smc
