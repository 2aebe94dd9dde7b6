# The Python module `smc` (docs/python.md): pybind11 and numpy from Debian (python3-pybind11,
# python3-numpy, python3-dev), its tests with pytest (python3-pytest), run by ctest.
# Debian's interpreter, whose numpy, pybind11 and pytest these are (not a pyenv shim on PATH)
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
set(SMC_PYTHON_COMPONENTS Interpreter Development.Module)
if(SMC_BUILD_BENCHMARKS)  # bench/smc-bench-python embeds the interpreter
  list(APPEND SMC_PYTHON_COMPONENTS Development.Embed)
endif()
# GLOBAL: bench/ links the embedding target too
find_package(Python3 REQUIRED COMPONENTS ${SMC_PYTHON_COMPONENTS} GLOBAL)
find_package(pybind11 2.10 CONFIG REQUIRED GLOBAL)

pybind11_add_module(smc_python NO_EXTRAS smc_module.cpp estimators.cpp)  # no LTO: a quiet, quick build
set_target_properties(smc_python PROPERTIES OUTPUT_NAME smc)
target_link_libraries(smc_python PRIVATE smc::smc)
if(TARGET smc_warnings)
  target_link_libraries(smc_python PRIVATE smc_warnings)
endif()

# the C++ side of the bit-identity test (tests/test_against_cpp.py)
add_executable(smc_python_reference reference.cpp)
set_target_properties(smc_python_reference PROPERTIES OUTPUT_NAME smc-python-reference)
target_link_libraries(smc_python_reference PRIVATE smc::smc)
if(TARGET smc_warnings)
  target_link_libraries(smc_python_reference PRIVATE smc_warnings)
endif()

if(SMC_BUILD_TESTS)
  add_test(NAME python_components
    COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
            ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_components PROPERTIES
    ENVIRONMENT "PYTHONPATH=$<TARGET_FILE_DIR:smc_python>;SMC_PYTHON_REFERENCE=$<TARGET_FILE:smc_python_reference>"
    TIMEOUT 300)
endif()
