// libFuzzer target for smc::load: any byte string must either load into a valid cache or throw
// smc::serialize_error; never crash, leak, hit UB or allocate without bound.
//   clang++ -fsanitize=fuzzer,address,undefined (see tests/fuzz/CMakeLists.txt)
#include <smc/estimator.hpp>
#include <smc/serialize.hpp>

#include <cstdint>
#include <sstream>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string bytes(reinterpret_cast<const char*>(data), size);
  // Odd first mutation byte: keep the input as it is (exercises the checksum); otherwise fix
  // the trailing checksum up first, so that mutations reach the structural validation.
  if (size >= 16 && (data[size / 2] & 1u) == 0) {
    const std::uint64_t h = smc::detail::fnv1a(data, size - 8);
    for (int i = 0; i < 8; ++i) bytes[size - 8 + std::size_t(i)] = char((h >> (8 * i)) & 0xffu);
  }
  std::istringstream in(bytes);
  try {
    const auto cache = smc::load<glm::vec3>(in, std::size_t(64) << 20);
    // a loaded cache must be usable: query it once everywhere it has leaves
    const smc::inscatter_estimator<smc::is1_cv2> est(cache);
    const smc::isotropic_phase iso;
    const auto s = est.begin({0.1f, 0.2f, 0.3f}, {0, 0, 1}, iso, {0.3f, 0.7f, 0.5f});
    if (!(s.pdf > 0.0f)) __builtin_trap();
  } catch (const smc::serialize_error&) {
  }
  return 0;
}
