find_package(benchmark CONFIG REQUIRED)
add_executable(smc-bench-directional bench_directional.cpp)
target_link_libraries(smc-bench-directional PRIVATE smc::smc benchmark::benchmark smc_warnings)
