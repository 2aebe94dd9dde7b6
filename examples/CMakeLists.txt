add_executable(smc-cache-demo cache_demo.cpp)
target_link_libraries(smc-cache-demo PRIVATE smc::smc smc_warnings)

# `cmake --workflow --preset demo` builds this target, which runs the demo.
add_custom_target(run_demo COMMAND smc-cache-demo USES_TERMINAL
  COMMENT "Running the smc demo")
