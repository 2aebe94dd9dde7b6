# SMC_SANITIZE: a ';'-list such as "address;undefined" or "thread", applied to this project's
# own targets (tests, examples, benchmarks) through smc_sanitizers, never to consumers.
add_library(smc_sanitizers INTERFACE)
set(SMC_SANITIZE "" CACHE STRING "Sanitizers for the project's own targets (address;undefined | thread)")
if(SMC_SANITIZE)
  list(JOIN SMC_SANITIZE "," _smc_san)
  target_compile_options(smc_sanitizers INTERFACE -fsanitize=${_smc_san}
    -fno-sanitize-recover=all -fno-omit-frame-pointer)
  target_link_options(smc_sanitizers INTERFACE -fsanitize=${_smc_san} -fno-sanitize-recover=all)
endif()
