find_package(Catch2 2 CONFIG REQUIRED)
include(Catch)

# Catch2's own main is third-party code: sanitizers yes, our -Werror no (g++ 12 -O1 reports
# a false maybe-uninitialized inside libstdc++'s <regex> there).
add_library(smc_test_main OBJECT test_main.cpp)
target_link_libraries(smc_test_main PUBLIC Catch2::Catch2 smc::smc smc_sanitizers)

set(SMC_TESTS
  test_statistics
  test_math
  test_direction
  test_partial_sum_tree
  test_bspline_grid
  test_directional_cache
  test_octree
  test_phase
  test_spherical_harmonics
  test_radiance_cache
  test_estimator
  test_vertex_distribution
  test_vertex_policy
  test_ray_estimator
  test_surface
  test_spectrum
  test_recorder
  test_serialize
  test_robustness
)
foreach(name IN LISTS SMC_TESTS)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE smc_test_main smc_warnings)
  catch_discover_tests(${name} PROPERTIES TIMEOUT 300)
endforeach()

# The reference integrator's tests (examples/render), when the examples are built.
if(SMC_BUILD_EXAMPLES)
  add_test(NAME repository_hygiene COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
    -DRENDER=$<TARGET_FILE:smc-render> -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/hygiene
    -P ${CMAKE_CURRENT_SOURCE_DIR}/hygiene/check.cmake)
  foreach(name test_render test_halfspace test_wavefront test_geometry test_medium test_settings)
    add_executable(${name} ${name}.cpp)
    target_link_libraries(${name} PRIVATE smc_test_main smc_render_core smc_warnings)
    catch_discover_tests(${name} PROPERTIES TIMEOUT 300)
  endforeach()
  target_link_libraries(test_settings PRIVATE CLI11::CLI11)  # settings.hpp's front ends
endif()
