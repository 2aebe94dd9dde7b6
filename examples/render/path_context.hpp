// What one path carries through the transports (examples/render/transports/): its random
// numbers, the recorder its records go to, its counters and what the efficiency policy knows
// about its pixel. Passed by reference down the recursion instead of four arguments.
#pragma once

#include "tracing.hpp"

#include <smc/random.hpp>

namespace render {

// What the efficiency policy needs to know about the pixel a path belongs to (renderer.hpp
// keeps it from the previous passes): the variance and cost of one of its samples, and the
// cost of one continuation with everything below it (costs in segments).
struct pixel_guide {
  float variance = 0.0f;  // 0: unknown (the roulette policy is used)
  float cost = 1.0f;
  float continuation_cost = 1.0f;
};

template <typename Recorder>
struct path_context {
  smc::pcg32& rng;
  Recorder& rec;
  path_stats& st;
  const pixel_guide& guide;
};

}  // namespace render
