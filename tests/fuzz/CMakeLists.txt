# libFuzzer target for smc::load (clang only): -DSMC_BUILD_FUZZERS=ON with CMAKE_CXX_COMPILER=clang++.
add_executable(smc-fuzz-load fuzz_load.cpp)
target_link_libraries(smc-fuzz-load PRIVATE smc::smc)
target_compile_options(smc-fuzz-load PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g)
target_link_options(smc-fuzz-load PRIVATE -fsanitize=fuzzer,address,undefined)

add_executable(smc-fuzz-corpus make_corpus.cpp)
target_link_libraries(smc-fuzz-corpus PRIVATE smc::smc)
