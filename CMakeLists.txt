cmake_minimum_required(VERSION 3.25)
project(smc VERSION 0.1.0
  DESCRIPTION "Sequential Monte Carlo radiance cache for volumetric path tracers"
  HOMEPAGE_URL "https://example.invalid/smc-radiance-cache"
  LANGUAGES CXX)

option(SMC_BUILD_TESTS "Build the unit tests" ${PROJECT_IS_TOP_LEVEL})
option(SMC_BUILD_EXAMPLES "Build the examples" ${PROJECT_IS_TOP_LEVEL})
option(SMC_BUILD_BENCHMARKS "Build the benchmarks" ${PROJECT_IS_TOP_LEVEL})
option(SMC_INSTALL "Generate the install rules" ${PROJECT_IS_TOP_LEVEL})
option(SMC_BUILD_FUZZERS "Build the libFuzzer targets (clang)" OFF)
# the Python module (examples/python, docs/python.md; on in the release preset)
option(SMC_BUILD_PYTHON "Build the Python module smc (pybind11, numpy)" OFF)

include(GNUInstallDirs)
find_package(glm CONFIG REQUIRED)
set(THREADS_PREFER_PTHREAD_FLAG ON)
find_package(Threads REQUIRED)

# ---- the library: header-only, C++17, GLM only --------------------------------------------
add_library(smc INTERFACE)
add_library(smc::smc ALIAS smc)
target_compile_features(smc INTERFACE cxx_std_17)
target_include_directories(smc INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# Threads: recorder.hpp's merge_stage runs std::threads by default
target_link_libraries(smc INTERFACE glm::glm Threads::Threads)

# ---- warnings for everything this project compiles itself (never forced on consumers) -----
if(PROJECT_IS_TOP_LEVEL)
  include(cmake/sanitizers.cmake)  # smc_sanitizers
  add_library(smc_warnings INTERFACE)
  target_compile_options(smc_warnings INTERFACE -Wall -Wextra -Wpedantic -Werror
    -Wshadow -Wconversion -Wno-sign-conversion)
  target_link_libraries(smc_warnings INTERFACE smc_sanitizers)
endif()

if(SMC_BUILD_EXAMPLES)
  # the reference integrator's command lines and images (Debian: libcli11-dev, libpng-dev)
  find_package(CLI11 CONFIG REQUIRED)
  find_package(PNG REQUIRED)
  find_package(embree 3 CONFIG REQUIRED)
  find_package(nlohmann_json 3 CONFIG REQUIRED)
  find_package(tinyobjloader CONFIG REQUIRED)
endif()
if(SMC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SMC_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(SMC_BUILD_PYTHON)  # before bench/, whose smc-bench-python times the module
  add_subdirectory(examples/python)
endif()
if(SMC_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(SMC_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SMC_BUILD_FUZZERS needs clang++ (libFuzzer)")
  endif()
  add_subdirectory(tests/fuzz)
endif()

# ---- install + package config (find_package(smc CONFIG)) ----------------------------------
if(SMC_INSTALL)
  include(CMakePackageConfigHelpers)
  install(DIRECTORY include/smc DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS smc EXPORT smcTargets)
  install(EXPORT smcTargets NAMESPACE smc::
    DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/smc)
  configure_package_config_file(cmake/smcConfig.cmake.in
    ${CMAKE_CURRENT_BINARY_DIR}/smcConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/smc)
  # header-only: any architecture may use the installed copy
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/smcConfigVersion.cmake
    COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/smcConfig.cmake
    ${CMAKE_CURRENT_BINARY_DIR}/smcConfigVersion.cmake
    DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/smc)
  install(FILES LICENSE DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/smc)
endif()
