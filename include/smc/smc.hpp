// Umbrella header: the whole library.
#pragma once

#include "smc/bspline_grid.hpp"
#include "smc/direction.hpp"
#include "smc/directional_cache.hpp"
#include "smc/estimator.hpp"
#include "smc/octree.hpp"
#include "smc/partial_sum_tree.hpp"
#include "smc/phase.hpp"
#include "smc/radiance_cache.hpp"
#include "smc/random.hpp"
#include "smc/recorder.hpp"
#include "smc/serialize.hpp"
#include "smc/spectrum.hpp"
#include "smc/strategy.hpp"
