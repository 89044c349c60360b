# Resume after a simulated kill reproduces the uninterrupted result:
# sweep A runs through; sweep B is killed abruptly mid-run (after the
# iteration reaching KILL steps, before that step's checkpoint), restarted
# with the same command, and must end with the same learning curve.
#   cmake -DRUNNER=<run_experiment> -DWORK=<folder> -DKILL=<steps> -DARGS="..." -P resume.cmake
separate_arguments(args UNIX_COMMAND "${ARGS}")
file(REMOVE_RECURSE "${WORK}")
execute_process(COMMAND ${RUNNER} ${args} --out ${WORK}/a RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "uninterrupted sweep failed (${rc}):\n${out}\n${err}")
endif()
execute_process(COMMAND ${RUNNER} ${args} --out ${WORK}/b --kill-after-steps ${KILL}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc EQUAL 0)
  message(FATAL_ERROR "the killed sweep was expected to die, it exited 0:\n${out}\n${err}")
endif()
if(EXISTS "${WORK}/b/summary.md")
  message(FATAL_ERROR "the killed sweep wrote its summary: it was not interrupted")
endif()
execute_process(COMMAND ${RUNNER} ${args} --out ${WORK}/b RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the resumed sweep failed (${rc}):\n${out}\n${err}")
endif()
file(GLOB curves RELATIVE "${WORK}/a" "${WORK}/a/*/seed*/curve.csv")
if(NOT curves)
  message(FATAL_ERROR "no curves in ${WORK}/a")
endif()
foreach(c IN LISTS curves)
  execute_process(COMMAND ${CMAKE_COMMAND} -DA=${WORK}/a/${c} -DB=${WORK}/b/${c} -P ${CMAKE_CURRENT_LIST_DIR}/compare_curves.cmake
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${err}")
  endif()
endforeach()
# A finished sweep run again does nothing more and keeps its results.
execute_process(COMMAND ${RUNNER} ${args} --out ${WORK}/b RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT out MATCHES "finished before")
  message(FATAL_ERROR "re-running a finished sweep failed or did not skip its runs (${rc}):\n${out}\n${err}")
endif()
message(STATUS "resumed sweep equals the uninterrupted one")
