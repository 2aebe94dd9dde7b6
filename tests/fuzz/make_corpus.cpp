// Writes the fuzzer's seed corpus: saved caches of a few shapes (fresh, refined, deeper).
#include <smc/smc.hpp>

#include <fstream>
#include <string>

int main(int argc, char** argv) {
  const std::string dir = argc > 1 ? argv[1] : ".";
  int index = 0;
  for (int records : {0, 300, 3000}) {  // small files: the fuzzer mutates them fast
    smc::radiance_cache_config c;
    c.threshold = 8.0;
    c.max_depth = 2;
    smc::radiance_cache<glm::vec3> cache(c);
    smc::pcg32 rng(std::uint64_t(records), 1);
    for (int i = 0; i < records; ++i) {
      const glm::vec3 x =
          glm::vec3(rng.next_float(), rng.next_float(), rng.next_float()) * 2.0f - 1.0f;
      const glm::vec3 w = smc::st_to_direction({rng.next_float(), rng.next_float()});
      cache.record<smc::cv_order::linear>(x, w, glm::vec3(1.0f + w.x, w.y, -0.5f));
    }
    std::ofstream out(dir + "/seed" + std::to_string(index++) + ".smc", std::ios::binary);
    smc::save(cache, out);
  }
  return 0;
}
