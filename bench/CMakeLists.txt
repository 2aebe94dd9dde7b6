find_package(benchmark CONFIG REQUIRED)
add_executable(smc-bench-directional bench_directional.cpp)
target_link_libraries(smc-bench-directional PRIVATE smc::smc benchmark::benchmark smc_warnings)
add_executable(smc-bench-estimator bench_estimator.cpp)
target_link_libraries(smc-bench-estimator PRIVATE smc::smc benchmark::benchmark smc_warnings)

if(TARGET smc_python)  # the module's overhead: Python batches against the C++ loop
  add_executable(smc-bench-python bench_python.cpp)
  target_link_libraries(smc-bench-python PRIVATE smc::smc benchmark::benchmark pybind11::embed
                                                 smc_warnings)
  target_compile_definitions(smc-bench-python PRIVATE
    SMC_PYTHON_MODULE_DIR="$<TARGET_FILE_DIR:smc_python>")
  add_dependencies(smc-bench-python smc_python)
endif()

add_executable(smc-convergence convergence.cpp)
target_link_libraries(smc-convergence PRIVATE smc::smc smc_warnings)
target_include_directories(smc-convergence PRIVATE ${PROJECT_SOURCE_DIR}/tests)

if(SMC_BUILD_EXAMPLES)  # the Figure 3 study runs the reference integrator
  add_executable(smc-figure3 figure3.cpp)
  target_link_libraries(smc-figure3 PRIVATE smc_render_core CLI11::CLI11 smc_warnings)
  target_compile_definitions(smc-figure3 PRIVATE SMC_REFERENCE_DIR="${PROJECT_SOURCE_DIR}/docs/data/ref")
  add_executable(smc-equal-time equal_time.cpp)
  target_link_libraries(smc-equal-time PRIVATE smc_render_core CLI11::CLI11 smc_warnings)
  add_executable(smc-halfspace-reference halfspace_reference.cpp)
  target_link_libraries(smc-halfspace-reference PRIVATE smc_render_core CLI11::CLI11 smc_warnings)
endif()
