// Float log1p for the per-segment hot path (ray_estimator.hpp: the inverse CDF of exponential
// distances): inline, branch-free, no libm call, within 4 ulp of the correctly rounded result
// on (-1, 1] (tests/test_math.cpp checks it against the double-precision function).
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

// sin and cos of 2π·s (s in turns; the sampled direction's φ, direction.hpp): inline, no libm
// call. s = q/4 + r with r ∈ [-1/8, 1/8] (exact for |s| < 2^21), then odd and even polynomials
// of x = 2π·r ∈ [-π/4, π/4] to x⁹ and x¹⁰ (truncation below 2e-9), rotated by q quarter turns.
// Within 2e-7 of the exact values (tests/test_math.cpp).
struct sin_cos {
  float sin, cos;
};
inline sin_cos sincos_turns(float s) {
  const float h = 4.0f * s + 0.5f;
  auto q = std::int32_t(h);
  q -= std::int32_t(float(q) > h);  // floor for negative s too
  const float x = 6.28318530717958647692f * (s - 0.25f * float(q)), x2 = x * x;
  float ps = 1.0f / 362880.0f;
  ps = ps * x2 - 1.0f / 5040.0f;
  ps = ps * x2 + 1.0f / 120.0f;
  ps = ps * x2 - 1.0f / 6.0f;
  const float sn = x + x * x2 * ps;
  float pc = 1.0f / 3628800.0f;
  pc = pc * x2 - 1.0f / 40320.0f;
  pc = pc * x2 + 1.0f / 720.0f;
  pc = pc * x2 - 1.0f / 24.0f;
  pc = pc * x2 + 0.5f;
  const float cs = 1.0f - x2 * pc;
  switch (q & 3) {
    case 0:
      return {sn, cs};
    case 1:
      return {cs, -sn};
    case 2:
      return {-sn, -cs};
    default:
      return {-cs, sn};
  }
}

}  // namespace smc
