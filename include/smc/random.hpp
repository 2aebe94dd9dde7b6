// PCG32 (O'Neill 2014): a small, fast generator with independent streams, so a renderer can
// give each pixel and sample its own reproducible sequence. The library itself never draws
// random numbers: every sampling function takes them explicitly.
#pragma once

#include <cstdint>

namespace smc {

class pcg32 {
 public:
  pcg32() : pcg32(0x853c49e6748fea9bULL, 0xda3e39cb94b95bdbULL) {}
  // seed selects the position, stream the sequence (any two streams are independent).
  pcg32(std::uint64_t seed, std::uint64_t stream) { reseed(seed, stream); }

  void reseed(std::uint64_t seed, std::uint64_t stream) {
    state_ = 0;
    inc_ = (stream << 1u) | 1u;
    next_uint();
    state_ += seed;
    next_uint();
  }

  std::uint32_t next_uint() {
    const std::uint64_t old = state_;
    state_ = old * 6364136223846793005ULL + inc_;
    const auto xorshifted = std::uint32_t(((old >> 18u) ^ old) >> 27u);
    const auto rot = std::uint32_t(old >> 59u);
    return (xorshifted >> rot) | (xorshifted << ((32u - rot) & 31u));
  }

  // Uniform in [0, 1): the top 24 bits, so the result is exactly representable and < 1.
  float next_float() { return float(next_uint() >> 8) * 0x1p-24f; }
  // Uniform in [0, 1) with 53 random bits.
  double next_double() {
    const std::uint64_t hi = next_uint(), lo = next_uint();
    return double(((hi << 32) | lo) >> 11) * 0x1p-53;
  }

 private:
  std::uint64_t state_ = 0, inc_ = 1;
};

}  // namespace smc
