# One runner per output folder: while another process holds <out>/.lock
# (here flock(1), with PID 4242 written into it), a runner refuses at once,
# naming that PID, before it reads or writes the folder's settings. Once the
# holder is gone the same command runs (no stale lock).
#   cmake -DRUNNER=<run_experiment> -DFLOCK=<flock> -DWORK=<folder> -DARGS="..." -P lock.cmake
separate_arguments(args UNIX_COMMAND "${ARGS}")
file(REMOVE_RECURSE "${WORK}")
file(MAKE_DIRECTORY "${WORK}")
execute_process(COMMAND ${FLOCK} ${WORK}/.lock sh -c "echo 4242 > \"$0\" && exec \"$@\"" ${WORK}/.lock
                        ${RUNNER} ${args} --out ${WORK}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err TIMEOUT 60)
if(NOT rc MATCHES "^[1-9][0-9]*$")
  message(FATAL_ERROR "the second runner was expected to refuse with an error exit, got '${rc}':\n${out}\n${err}")
endif()
if(NOT err MATCHES "is in use by another runner \\(pid 4242")
  message(FATAL_ERROR "the refusal does not name the holder's PID:\n${out}\n${err}")
endif()
if(EXISTS "${WORK}/config.json")
  message(FATAL_ERROR "the refused runner wrote ${WORK}/config.json")
endif()
execute_process(COMMAND ${RUNNER} ${args} --out ${WORK} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err
                TIMEOUT 300)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "with the lock free the runner failed (${rc}):\n${out}\n${err}")
endif()
message(STATUS "a locked --out is refused with the holder's PID; a free one runs")
