// Spectrum adaptor: the few operations the cache needs from a radiance type.
//
// Supported out of the box: an arithmetic scalar (float, double: one channel) and any
// glm::vec<L, T> with floating-point T (vec3 for RGB, dvec3, vec4, ...). Other spectrum types
// plug in by specialising smc::spectrum_traits (the nanoflann-style adaptor concept).
//
// Everything the library does with a Spectrum S, and so all a user type must provide:
//   - copy construction and assignment;
//   - a + b and a - b for a, b of type S;
//   - a * s for s of type spectrum_traits<S>::scalar (the library converts its own float
//     factors to that type first, through smc::scale);
//   - spectrum_traits<S> with members
//       scalar         the channel type (float or double),
//       wide           a spectrum whose channels are double (exact running sums; may be S),
//       channels       the channel count (int, static constexpr),
//       zero()         the zero spectrum,
//       get(s, c), set(s, c, v)  channel c as a scalar;
//     and the same for spectrum_traits<wide> (get/set/zero only).
// tests/test_spectrum.cpp instantiates float, double, dvec3, vec4 and such a user type.
#pragma once

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include <cmath>
#include <limits>
#include <type_traits>

namespace smc {

template <typename S, typename Enable = void>
struct spectrum_traits;

// One channel: float or double.
template <typename S>
struct spectrum_traits<S, std::enable_if_t<std::is_floating_point_v<S>>> {
  using scalar = S;
  using wide = double;
  static constexpr int channels = 1;
  static constexpr S zero() { return S(0); }
  static scalar get(const S& s, int) { return s; }
  static void set(S& s, int, scalar v) { s = v; }
};

// glm::vec<L, T, Q>: L channels.
template <glm::length_t L, typename T, glm::qualifier Q>
struct spectrum_traits<glm::vec<L, T, Q>, std::enable_if_t<std::is_floating_point_v<T>>> {
  using scalar = T;
  using wide = glm::vec<L, double, Q>;
  static constexpr int channels = int(L);
  static glm::vec<L, T, Q> zero() { return glm::vec<L, T, Q>(T(0)); }
  static scalar get(const glm::vec<L, T, Q>& s, int c) { return s[c]; }
  static void set(glm::vec<L, T, Q>& s, int c, scalar v) { s[c] = v; }
};

template <typename S>
using scalar_of = typename spectrum_traits<S>::scalar;

template <typename S>
using wide_of = typename spectrum_traits<S>::wide;

template <typename S>
constexpr int channels_of = spectrum_traits<S>::channels;

// s · f with f converted to the spectrum's scalar type (so dvec3 works with float factors).
template <typename S, typename F>
S scale(const S& s, F f) {
  static_assert(std::is_arithmetic_v<F>, "scale by a number");
  return s * scalar_of<S>(f);
}

// Converts channel by channel between two spectrum types of the same channel count.
template <typename To, typename From>
To convert_spectrum(const From& from) {
  static_assert(channels_of<To> == channels_of<From>, "channel counts differ");
  To to = spectrum_traits<To>::zero();
  for (int c = 0; c < channels_of<From>; ++c)
    spectrum_traits<To>::set(to, c, scalar_of<To>(spectrum_traits<From>::get(from, c)));
  return to;
}

// True when every channel is finite (no NaN, no ±Inf).
template <typename S>
bool is_finite(const S& s) {
  for (int c = 0; c < channels_of<S>; ++c)
    if (!std::isfinite(spectrum_traits<S>::get(s, c))) return false;
  return true;
}

// v where finite; ±Inf channels become ±(largest finite value), NaN channels fallback's.
template <typename S>
S finite_or(const S& v, const S& fallback) {
  using tr = spectrum_traits<S>;
  S out = v;
  for (int c = 0; c < channels_of<S>; ++c) {
    const auto x = tr::get(v, c);
    if (std::isnan(x))
      tr::set(out, c, tr::get(fallback, c));
    else if (std::isinf(x))
      tr::set(out, c,
              x > 0 ? std::numeric_limits<scalar_of<S>>::max()
                    : -std::numeric_limits<scalar_of<S>>::max());
  }
  return out;
}

// Mean over channels of |a - b| (method.md, "Directional cache": the residual q learns), in double:
// huge finite inputs cannot overflow.
template <typename A, typename B>
double mean_abs_difference(const A& a, const B& b) {
  static_assert(channels_of<A> == channels_of<B>, "channel counts differ");
  double sum = 0.0;
  for (int c = 0; c < channels_of<A>; ++c)
    sum += std::abs(double(spectrum_traits<A>::get(a, c)) - double(spectrum_traits<B>::get(b, c)));
  return sum / channels_of<A>;
}

// Mean over channels.
template <typename S>
double channel_mean(const S& s) {
  double sum = 0.0;
  for (int c = 0; c < channels_of<S>; ++c) sum += double(spectrum_traits<S>::get(s, c));
  return sum / channels_of<S>;
}

}  // namespace smc
