# An --out path with a double quote, apostrophes and a shell command in it is
# only ever a path: gnuplot runs without a shell, so no command runs (no
# PWNED file), and the PNGs are written (with gnuplot, PNG=ON). Then gnuplot
# is replaced by one that fails: the runner says so and claims no PNG.
#   cmake -DRUNNER=<run_experiment> -DWORK=<folder> -DARGS="..." -DPNG=ON|OFF -P quote_path.cmake
separate_arguments(args UNIX_COMMAND "${ARGS}")
file(REMOVE_RECURSE "${WORK}")
file(MAKE_DIRECTORY "${WORK}")
set(out "${WORK}/q\"x'; touch PWNED; echo '")
execute_process(COMMAND ${RUNNER} ${args} --out "${out}" WORKING_DIRECTORY ${WORK}
                RESULT_VARIABLE rc OUTPUT_VARIABLE stdout ERROR_VARIABLE stderr TIMEOUT 300)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the sweep failed (${rc}):\n${stdout}\n${stderr}")
endif()
if(EXISTS "${WORK}/PWNED")
  message(FATAL_ERROR "a command in the --out path was executed (${WORK}/PWNED exists)")
endif()
if(NOT EXISTS "${out}/summary.md" OR NOT EXISTS "${out}/curves.svg")
  message(FATAL_ERROR "the sweep did not write its outputs into the quoted folder")
endif()
if(PNG)
  foreach(png curves.png final.png)
    if(NOT EXISTS "${out}/${png}")
      message(FATAL_ERROR "gnuplot is installed but ${png} is missing:\n${stdout}\n${stderr}")
    endif()
  endforeach()
  if(NOT stdout MATCHES "curves\\.png,final\\.png}")
    message(FATAL_ERROR "the PNGs were written but the summary line does not list them:\n${stdout}")
  endif()
else()
  message(STATUS "no gnuplot: the PNG part is skipped")
endif()

# A gnuplot that fails: no PNG may be claimed, and none may be left behind.
set(fake "${WORK}/fakebin")
file(WRITE "${WORK}/gnuplot" "#!/bin/sh\necho 'gnuplot: simulated failure' >&2\nexit 3\n")
file(COPY "${WORK}/gnuplot" DESTINATION "${fake}"
     FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
execute_process(COMMAND ${CMAKE_COMMAND} -E env "PATH=${fake}:$ENV{PATH}" ${RUNNER} ${args} --out "${out}"
                WORKING_DIRECTORY ${WORK} RESULT_VARIABLE rc OUTPUT_VARIABLE stdout ERROR_VARIABLE stderr TIMEOUT 300)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the finished sweep run again failed (${rc}):\n${stdout}\n${stderr}")
endif()
if(NOT stderr MATCHES "gnuplot failed \\(exit status 3")
  message(FATAL_ERROR "the gnuplot failure is not reported:\n${stderr}")
endif()
if(stdout MATCHES "\\.png")
  message(FATAL_ERROR "the summary claims PNGs that gnuplot did not write:\n${stdout}")
endif()
if(EXISTS "${out}/curves.png" OR EXISTS "${out}/final.png")
  message(FATAL_ERROR "stale PNGs are left next to the new SVGs")
endif()
message(STATUS "the quoted --out ran no command; the PNG claim is honest")
