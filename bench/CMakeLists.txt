find_package(benchmark CONFIG REQUIRED)
add_executable(smc-bench-directional bench_directional.cpp)
target_link_libraries(smc-bench-directional PRIVATE smc::smc benchmark::benchmark smc_warnings)
add_executable(smc-bench-estimator bench_estimator.cpp)
target_link_libraries(smc-bench-estimator PRIVATE smc::smc benchmark::benchmark smc_warnings)

add_executable(smc-convergence convergence.cpp)
target_link_libraries(smc-convergence PRIVATE smc::smc smc_warnings)
target_include_directories(smc-convergence PRIVATE ${PROJECT_SOURCE_DIR}/tests)
