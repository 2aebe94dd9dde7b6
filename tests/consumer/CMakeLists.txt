# A tiny out-of-tree consumer: builds against smc by find_package (an installed copy),
# add_subdirectory or FetchContent, chosen by SMC_CONSUME. Used by .ci/run.
cmake_minimum_required(VERSION 3.25)
project(smc_consumer LANGUAGES CXX)

set(SMC_CONSUME "find_package" CACHE STRING "find_package | subdirectory | fetchcontent")
set(SMC_SOURCE_DIR "" CACHE PATH "smc source tree (subdirectory, fetchcontent)")

if(SMC_CONSUME STREQUAL "find_package")
  find_package(smc 0.1 CONFIG REQUIRED)
elseif(SMC_CONSUME STREQUAL "subdirectory")
  add_subdirectory(${SMC_SOURCE_DIR} smc)
elseif(SMC_CONSUME STREQUAL "fetchcontent")
  include(FetchContent)
  FetchContent_Declare(smc SOURCE_DIR ${SMC_SOURCE_DIR})
  FetchContent_MakeAvailable(smc)
else()
  message(FATAL_ERROR "unknown SMC_CONSUME '${SMC_CONSUME}'")
endif()

if(SMC_BUILD_TESTS OR SMC_BUILD_EXAMPLES OR SMC_BUILD_BENCHMARKS)
  message(FATAL_ERROR "smc built its tests/examples/benchmarks as a subproject")
endif()

add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE smc::smc)
# the library headers must compile warning-free under a strict consumer
target_compile_options(consumer PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Werror)
