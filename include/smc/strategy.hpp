// The paper's six strategies (§5, Fig. 3) as compile-time policies: importance sampling
// is0 (sample the phase function) or is1 (sample the cache's piecewise-constant PDF, §4.2),
// times control variate cv0 (none), cv1 (order-0 B-spline) or cv2 (order-1 B-spline, §4.1).
// is0_cv0 is plain Monte Carlo; is1_cv2 is the paper's method.
#pragma once

#include "smc/bspline_grid.hpp"

namespace smc {

template <bool ImportanceSampling, cv_order ControlVariate>
struct strategy {
  static constexpr bool importance_sampling = ImportanceSampling;
  static constexpr cv_order control_variate = ControlVariate;
  static constexpr bool uses_cache = ImportanceSampling || ControlVariate != cv_order::none;
  static constexpr const char* name() {
    if constexpr (ImportanceSampling) {
      return ControlVariate == cv_order::none       ? "is1_cv0"
             : ControlVariate == cv_order::constant ? "is1_cv1"
                                                    : "is1_cv2";
    } else {
      return ControlVariate == cv_order::none       ? "is0_cv0"
             : ControlVariate == cv_order::constant ? "is0_cv1"
                                                    : "is0_cv2";
    }
  }
};

using is0_cv0 = strategy<false, cv_order::none>;
using is0_cv1 = strategy<false, cv_order::constant>;
using is0_cv2 = strategy<false, cv_order::linear>;
using is1_cv0 = strategy<true, cv_order::none>;
using is1_cv1 = strategy<true, cv_order::constant>;
using is1_cv2 = strategy<true, cv_order::linear>;

// Calls f(Strategy{}) for the strategy named `name` ("mc" = is0_cv0); false if unknown.
// Lets a program map a runtime option onto the six instantiations.
template <typename F>
bool dispatch_strategy(const char* name, F&& f) {
  auto is = [&](const char* s) {
    const char* a = name;
    while (*a && *a == *s) ++a, ++s;
    return *a == *s;
  };
  if (is("mc") || is("is0_cv0")) return f(is0_cv0{}), true;
  if (is("is0_cv1")) return f(is0_cv1{}), true;
  if (is("is0_cv2")) return f(is0_cv2{}), true;
  if (is("is1_cv0")) return f(is1_cv0{}), true;
  if (is("is1_cv1")) return f(is1_cv1{}), true;
  if (is("is1_cv2")) return f(is1_cv2{}), true;
  return false;
}

}  // namespace smc
