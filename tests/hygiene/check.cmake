# Hygiene a newcomer meets, checked as a test (cmake -P):
#   - no in-source configure output is tracked (CMakeFiles/, CMakeCache.txt);
#   - the docs say what a feature is, not which issue asked for it;
#   - a progress bar writing to a file (not a terminal) prints plain lines, no carriage returns.
# Arguments: -DSOURCE_DIR=... -DRENDER=<smc-render> -DWORK_DIR=<a scratch directory>
find_program(GIT git)
if(GIT AND EXISTS "${SOURCE_DIR}/.git")
  execute_process(COMMAND "${GIT}" ls-files CMakeFiles CMakeCache.txt
    WORKING_DIRECTORY "${SOURCE_DIR}" OUTPUT_VARIABLE tracked OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT tracked STREQUAL "")
    message(FATAL_ERROR "in-source configure output is tracked:\n${tracked}")
  endif()
endif()

file(GLOB docs "${SOURCE_DIR}/docs/*.md" "${SOURCE_DIR}/README.md")
foreach(doc IN LISTS docs)
  file(STRINGS "${doc}" lines REGEX "[Ii]ssue [0-9]")
  if(lines)
    message(FATAL_ERROR "${doc} names an issue number instead of the feature:\n${lines}")
  endif()
endforeach()

file(MAKE_DIRECTORY "${WORK_DIR}")
execute_process(COMMAND "${RENDER}" --strategy mc --estimator free-flight --width 16 --height 16
  --time 6 --threads 1
  ERROR_FILE "${WORK_DIR}/progress.log" OUTPUT_QUIET RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "smc-render failed (${rc})")
endif()
file(READ "${WORK_DIR}/progress.log" log HEX)
if(log MATCHES "0d")
  message(FATAL_ERROR "the progress output to a file contains carriage returns")
endif()
file(READ "${WORK_DIR}/progress.log" text)
if(NOT text MATCHES "ETA")
  message(FATAL_ERROR "no progress line in a 6 s render's log:\n${text}")
endif()
