# A command that must fail cleanly: a non-zero exit status (not a crash, an
# abort or a signal), a message matching REGEX, and, when NOT_CREATED is
# given, nothing written there (the flags are checked before any work).
#   cmake "-DCMD=prog|arg|..." -DREGEX=<regex> [-DFORBID=<regex>] [-DNOT_CREATED=<path>] -P expect_error.cmake
# CMD's items are separated by '|'; the item <empty> is an empty argument.
# The command runs through `sh -c 'exec ...'` (each item single-quoted) so
# that an empty argument survives; exec keeps a crash visible here.
string(REPLACE "|" ";" items "${CMD}")
set(line "exec")
foreach(item IN LISTS items)
  if(item STREQUAL "<empty>")
    set(item "")
  endif()
  string(APPEND line " '${item}'")
endforeach()
if(NOT_CREATED)
  file(REMOVE_RECURSE "${NOT_CREATED}")
endif()
execute_process(COMMAND sh -c "${line}" RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 120)
set(all "${out}${err}")
if(NOT rc MATCHES "^[0-9]+$")
  message(FATAL_ERROR "expected a clean error exit, got '${rc}' (crash, abort or timeout):\n${all}")
endif()
if(rc EQUAL 0)
  message(FATAL_ERROR "expected a non-zero exit status, got 0:\n${all}")
endif()
if(NOT all MATCHES "${REGEX}")
  message(FATAL_ERROR "the message does not match '${REGEX}':\n${all}")
endif()
if(FORBID AND all MATCHES "${FORBID}")
  message(FATAL_ERROR "the message matches '${FORBID}', which it must not:\n${all}")
endif()
if(NOT_CREATED AND EXISTS "${NOT_CREATED}")
  message(FATAL_ERROR "'${NOT_CREATED}' was created: the error came after work had started")
endif()
message(STATUS "clean error (exit ${rc}): ${all}")
