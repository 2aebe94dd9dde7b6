add_executable(smc-cache-demo cache_demo.cpp)
target_link_libraries(smc-cache-demo PRIVATE smc::smc smc_warnings)

add_executable(smc-staged-threads staged_threads.cpp)
target_link_libraries(smc-staged-threads PRIVATE smc::smc Threads::Threads smc_warnings)
add_test(NAME staged_threads_example_is_deterministic COMMAND smc-staged-threads)

add_executable(smc-mis-nee mis_nee.cpp)
target_link_libraries(smc-mis-nee PRIVATE smc::smc smc_warnings)
add_test(NAME mis_nee_example COMMAND smc-mis-nee)

# The reference integrator (examples/render): a library for the tests and the study, and the
# smc-render program. From Debian: CLI11 (libcli11-dev), libpng (libpng-dev), Embree
# (libembree-dev: the triangle BVH), nlohmann-json (nlohmann-json3-dev: scene files) and
# tinyobjloader (libtinyobjloader-dev: meshes) and NanoVDB (libnanovdb-dev, header-only:
# voxel densities).
find_path(NANOVDB_INCLUDE_DIR nanovdb/NanoVDB.h REQUIRED)
add_library(smc_render_core STATIC render/image.cpp render/geometry.cpp render/scene_file.cpp
  render/medium.cpp)
target_include_directories(smc_render_core SYSTEM PRIVATE ${NANOVDB_INCLUDE_DIR})
target_include_directories(smc_render_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/render)
target_link_libraries(smc_render_core PUBLIC smc::smc PNG::PNG Threads::Threads embree
  PRIVATE nlohmann_json::nlohmann_json tinyobjloader::tinyobjloader smc_warnings)
target_compile_definitions(smc_render_core PRIVATE
  SMC_SCENE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/scenes")

add_executable(smc-render render/render.cpp)
target_link_libraries(smc-render PRIVATE smc_render_core CLI11::CLI11 smc_warnings)

add_executable(smc-demo render/demo.cpp)
target_link_libraries(smc-demo PRIVATE smc_render_core CLI11::CLI11 smc_warnings)
target_compile_definitions(smc-demo PRIVATE
  SMC_DEMO_REFERENCE="${PROJECT_SOURCE_DIR}/docs/data/ref/ref_albedo0.8_64_spp1048576.pfm")

# `cmake --workflow --preset demo` builds this target, which runs the demo (≈ 20 s).
add_custom_target(run_demo COMMAND smc-demo --png ${CMAKE_BINARY_DIR}/demo.png USES_TERMINAL
  COMMENT "Running the smc demo: plain MC vs the SMC radiance cache at equal time")

add_executable(smc-inspect inspect/inspect.cpp)
target_link_libraries(smc-inspect PRIVATE smc_render_core CLI11::CLI11 smc_warnings)
