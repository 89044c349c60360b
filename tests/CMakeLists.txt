find_package(Catch2 2.13 REQUIRED)
include(Catch)

# One Catch2 main shared by every test executable.
add_library(mpirl_catch_main OBJECT catch_main.cpp)
target_link_libraries(mpirl_catch_main PUBLIC Catch2::Catch2)

set(MPIRL_TEST_FILTER "" CACHE STRING "Only compile test files whose path matches this regex (empty: all)")
set(MPIRL_TEST_SPEC "")
if(MPIRL_FAST_TESTS_ONLY)
  set(MPIRL_TEST_SPEC "~[slow]")
endif()

# One executable per layer: every .cpp in tests/<layer>/ is compiled into
# mpirl_test_<layer>, and each Catch2 test case becomes a ctest test.
function(mpirl_add_test_layer layer)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/*.cpp)
  if(MPIRL_TEST_FILTER)  # developer aid: build only the test files matching a regex
    list(FILTER sources INCLUDE REGEX "${MPIRL_TEST_FILTER}")
  endif()
  if(NOT sources)
    return()
  endif()
  add_executable(mpirl_test_${layer} ${sources} $<TARGET_OBJECTS:mpirl_catch_main>)
  target_link_libraries(mpirl_test_${layer} PRIVATE mpirl::mpirl Catch2::Catch2 mpirl_dev_flags ${ARG_LIBS})
  target_compile_definitions(mpirl_test_${layer} PRIVATE
    MPIRL_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
    MPIRL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  catch_discover_tests(mpirl_test_${layer}
    TEST_PREFIX "${layer}: "
    TEST_SPEC ${MPIRL_TEST_SPEC}
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
    PROPERTIES LABELS ${layer})
endfunction()

mpirl_add_test_layer(core)
mpirl_add_test_layer(nn)
mpirl_add_test_layer(rl)
mpirl_add_test_layer(envs)
if(MPIRL_WITH_HDF5)
  mpirl_add_test_layer(data LIBS mpirl::hdf5)
  # A host program that catches a failed demo save (a write failing in the
  # kernel, see tests/fault/) must exit with status 0: the crash this guards
  # against happened in HDF5's shutdown at exit, so it needs its own process.
  add_executable(mpirl_fault_demo_save fault/demo_save_exit.cpp)
  target_link_libraries(mpirl_fault_demo_save PRIVATE mpirl::hdf5 mpirl_dev_flags)
  add_test(NAME "data: a host program exits cleanly after a failed demo save"
           COMMAND mpirl_fault_demo_save ${CMAKE_CURRENT_BINARY_DIR}/fault_demo_save)
  set_tests_properties("data: a host program exits cleanly after a failed demo save" PROPERTIES LABELS data)
endif()

# Python users can open our demo files: a Catch2 case writes one, then h5py
# reads it and checks the arrays and attributes. Skipped without h5py.
set(MPIRL_H5PY_PYTHON "/usr/bin/python3" CACHE FILEPATH "Python interpreter with h5py for the demo-file check")
if(TARGET mpirl_test_data AND EXISTS "${MPIRL_H5PY_PYTHON}")
  execute_process(COMMAND "${MPIRL_H5PY_PYTHON}" -c "import h5py" RESULT_VARIABLE mpirl_no_h5py
                  OUTPUT_QUIET ERROR_QUIET)
  if(mpirl_no_h5py EQUAL 0)
    set(h5py_file ${CMAKE_CURRENT_BINARY_DIR}/h5py_check.hdf5)
    add_test(NAME "data: write a demo file for h5py"
             COMMAND mpirl_test_data "HDF5: file for the h5py check")
    set_tests_properties("data: write a demo file for h5py" PROPERTIES
      ENVIRONMENT "MPIRL_H5PY_FILE=${h5py_file}" FIXTURES_SETUP mpirl_h5py_file LABELS data)
    add_test(NAME "data: h5py reads mpirl demo files"
             COMMAND "${MPIRL_H5PY_PYTHON}" ${CMAKE_CURRENT_SOURCE_DIR}/data/check_h5py.py ${h5py_file})
    set_tests_properties("data: h5py reads mpirl demo files" PROPERTIES
      FIXTURES_REQUIRED mpirl_h5py_file LABELS data)
  else()
    message(STATUS "h5py not importable by ${MPIRL_H5PY_PYTHON}: the h5py demo-file test is skipped")
  endif()
endif()
mpirl_add_test_layer(reward)
mpirl_add_test_layer(irl)
mpirl_add_test_layer(eval)
if(MPIRL_WITH_BOX2D)
  mpirl_add_test_layer(box2d LIBS mpirl::box2d_envs)
endif()

# Every public header compiles on its own (include what you use).
option(MPIRL_HEADER_CHECK "Compile every public header on its own and all together" ON)
file(GLOB_RECURSE mpirl_headers CONFIGURE_DEPENDS RELATIVE ${PROJECT_SOURCE_DIR}/include
  ${PROJECT_SOURCE_DIR}/include/mpirl/*.hpp)
set(header_sources "")
foreach(h IN LISTS mpirl_headers)
  if(h MATCHES "envs/box2d/" AND NOT MPIRL_WITH_BOX2D)
    continue()
  endif()
  if(h MATCHES "data/hdf5" AND NOT MPIRL_WITH_HDF5)
    continue()
  endif()
  string(MAKE_C_IDENTIFIER "${h}" id)
  set(src ${CMAKE_CURRENT_BINARY_DIR}/header_check/${id}.cpp)
  file(CONFIGURE OUTPUT ${src} CONTENT "#include \"${h}\"\n#include \"${h}\"\n")
  list(APPEND header_sources ${src})
endforeach()
# ...and all of them together in one TU (catches clashing definitions).
set(all_includes "")
foreach(h IN LISTS mpirl_headers)
  if((h MATCHES "envs/box2d/" AND NOT MPIRL_WITH_BOX2D) OR (h MATCHES "data/hdf5" AND NOT MPIRL_WITH_HDF5))
    continue()
  endif()
  string(APPEND all_includes "#include \"${h}\"\n")
endforeach()
file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/header_check/all_headers.cpp CONTENT "${all_includes}")
list(APPEND header_sources ${CMAKE_CURRENT_BINARY_DIR}/header_check/all_headers.cpp)
if(MPIRL_HEADER_CHECK)
  add_library(mpirl_header_check OBJECT ${header_sources})
  target_link_libraries(mpirl_header_check PRIVATE mpirl::mpirl mpirl_dev_flags)
  if(MPIRL_WITH_BOX2D)
    target_link_libraries(mpirl_header_check PRIVATE mpirl::box2d_envs)
  endif()
  if(MPIRL_WITH_HDF5)
    target_link_libraries(mpirl_header_check PRIVATE mpirl::hdf5)
  endif()
endif()

# Consumer test: install this build into a private prefix, then configure and
# build a separate project against it with find_package(mpirl CONFIG).
set(consumer_prefix ${CMAKE_CURRENT_BINARY_DIR}/consumer-prefix)
set(consumer_build ${CMAKE_CURRENT_BINARY_DIR}/consumer-build)
add_test(NAME "consumer: install"
  COMMAND ${CMAKE_COMMAND} --install ${PROJECT_BINARY_DIR} --prefix ${consumer_prefix})
add_test(NAME "consumer: configure and build"
  COMMAND ${CMAKE_COMMAND} -E env CCACHE_DISABLE=0
          ${CMAKE_CTEST_COMMAND} --build-and-test ${CMAKE_CURRENT_SOURCE_DIR}/consumer ${consumer_build}
          --build-generator ${CMAKE_GENERATOR}
          --build-options -DCMAKE_PREFIX_PATH=${consumer_prefix} -DCMAKE_BUILD_TYPE=Release
                          -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
          --test-command ${consumer_build}/mpirl_consumer)
set_tests_properties("consumer: install" PROPERTIES FIXTURES_SETUP mpirl_consumer LABELS consumer)
set_tests_properties("consumer: configure and build" PROPERTIES FIXTURES_REQUIRED mpirl_consumer LABELS consumer)

# Test names must survive catch_discover_tests (no ';').
add_test(NAME "lint: test case names"
  COMMAND ${CMAKE_COMMAND} -DDIR=${CMAKE_CURRENT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_test_names.cmake)

# The experiment runner (examples/run_experiment.cpp), end to end: flag
# errors, a tiny sweep producing every output file, resume after a kill.
if(MPIRL_BUILD_EXAMPLES)
  set(runner $<TARGET_FILE:run_experiment>)
  set(runner_tiny --layout umaze --horizon 100 --pool-demos 5 --eval-episodes 2 --jobs 2)
  foreach(bad "--methods;foo" "--steps;-5" "--env;moon" "--pool-tasks;1,x" "--seeds;0" "--pool-tasks;0")
    string(REPLACE ";" " " name "${bad}")
    add_test(NAME "runner: rejects ${name}" COMMAND ${runner} ${bad} --steps 100 --out ${CMAKE_CURRENT_BINARY_DIR}/runner_bad)
    set_tests_properties("runner: rejects ${name}" PROPERTIES WILL_FAIL ON LABELS runner)
  endforeach()
  add_test(NAME "runner: unknown method is named" COMMAND ${runner} --methods mpirl,foo --out ${CMAKE_CURRENT_BINARY_DIR}/runner_bad)
  set_tests_properties("runner: unknown method is named" PROPERTIES
    PASS_REGULAR_EXPRESSION "unknown method 'foo'" LABELS runner)
  add_test(NAME "runner: target task inside the pool is named" COMMAND ${runner} ${runner_tiny} --methods bc --seeds 1
           --pool-tasks 0,1 --steps 100 --out ${CMAKE_CURRENT_BINARY_DIR}/runner_bad2)
  set_tests_properties("runner: target task inside the pool is named" PROPERTIES
    PASS_REGULAR_EXPRESSION "must not contain the target task 0" LABELS runner)

  set(sweep ${CMAKE_CURRENT_BINARY_DIR}/runner_sweep)
  add_test(NAME "runner: tiny sweep" COMMAND ${CMAKE_COMMAND} -E rm -rf ${sweep})
  add_test(NAME "runner: tiny sweep runs" COMMAND ${runner} ${runner_tiny} --methods bc,mpirl --seeds 2 --steps 4000
           --eval-interval 2000 --checkpoint-interval 2000 --out ${sweep})
  find_program(MPIRL_GNUPLOT gnuplot)
  set(want_png OFF)
  if(MPIRL_GNUPLOT)
    set(want_png ON)
  endif()
  add_test(NAME "runner: tiny sweep wrote every output" COMMAND ${CMAKE_COMMAND} -DOUT=${sweep} "-DMETHODS=bc;mpirl"
           "-DSEEDS=0;1" -DPNG=${want_png} -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/check_sweep.cmake)
  set_tests_properties("runner: tiny sweep" PROPERTIES FIXTURES_SETUP runner_clean LABELS runner)
  set_tests_properties("runner: tiny sweep runs" PROPERTIES FIXTURES_REQUIRED runner_clean FIXTURES_SETUP runner_sweep LABELS runner)
  set_tests_properties("runner: tiny sweep wrote every output" PROPERTIES FIXTURES_REQUIRED runner_sweep LABELS runner)

  # Every environment family runs end to end (tasks by name, a tiny budget).
  set(families "block-stacking|purple_on_blue|green_on_white,black_on_blue")
  if(MPIRL_WITH_BOX2D)
    list(APPEND families "tabletop|door-open|reach,drawer-close")
  endif()
  foreach(fam IN LISTS families)
    string(REPLACE "|" ";" parts "${fam}")
    list(GET parts 0 env)
    list(GET parts 1 target)
    list(GET parts 2 pool)
    set(dir ${CMAKE_CURRENT_BINARY_DIR}/runner_${env})
    add_test(NAME "runner: ${env} sweep" COMMAND ${CMAKE_COMMAND} -E rm -rf ${dir})
    add_test(NAME "runner: ${env} sweep runs" COMMAND ${runner} --env ${env} --target ${target} --pool-tasks ${pool}
             --horizon 60 --target-demos 2 --pool-demos 3 --eval-episodes 2 --jobs 2 --methods bc,gail --seeds 1
             --steps 2000 --eval-interval 1000 --checkpoint-interval 1000 --out ${dir})
    add_test(NAME "runner: ${env} sweep wrote every output" COMMAND ${CMAKE_COMMAND} -DOUT=${dir} "-DMETHODS=bc;gail"
             "-DSEEDS=0" -DPNG=${want_png} -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/check_sweep.cmake)
    set_tests_properties("runner: ${env} sweep" PROPERTIES FIXTURES_SETUP runner_${env}_clean LABELS runner)
    set_tests_properties("runner: ${env} sweep runs" PROPERTIES FIXTURES_REQUIRED runner_${env}_clean
                         FIXTURES_SETUP runner_${env} PASS_REGULAR_EXPRESSION "target ${target} \\(2 demos\\)" LABELS runner)
    set_tests_properties("runner: ${env} sweep wrote every output" PROPERTIES FIXTURES_REQUIRED runner_${env} LABELS runner)
  endforeach()
  # An analysis (--vary): one sweep per value, then the table and bar chart.
  set(vary_dir ${CMAKE_CURRENT_BINARY_DIR}/runner_vary)
  add_test(NAME "runner: analysis" COMMAND ${CMAKE_COMMAND} -E rm -rf ${vary_dir})
  add_test(NAME "runner: analysis runs" COMMAND ${runner} --env block-stacking --horizon 60 --target-demos 2
           --pool-demos 3 --eval-episodes 2 --jobs 2 --methods bc,gail --seeds 1 --steps 2000 --eval-interval 1000
           --vary "pool-tasks=purple_on_green,purple_on_white/green_on_white" --vary-labels same-pick,different-all
           --out ${vary_dir})
  add_test(NAME "runner: analysis wrote every output" COMMAND ${CMAKE_COMMAND} -DOUT=${vary_dir}
           -DKEY=pool-tasks "-DLABELS=same-pick;different-all" "-DMETHODS=bc;gail" -DPNG=${want_png}
           -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/check_analysis.cmake)
  set_tests_properties("runner: analysis" PROPERTIES FIXTURES_SETUP runner_vary_clean LABELS runner)
  set_tests_properties("runner: analysis runs" PROPERTIES FIXTURES_REQUIRED runner_vary_clean
                       FIXTURES_SETUP runner_vary LABELS runner)
  set_tests_properties("runner: analysis wrote every output" PROPERTIES FIXTURES_REQUIRED runner_vary LABELS runner)
  foreach(bad "--vary;foo=1" "--vary;target-demos=1,x" "--vary;pool-count=1,9" "--vary-labels;a")
    string(REPLACE ";" " " name "${bad}")
    add_test(NAME "runner: rejects ${name}" COMMAND ${runner} ${bad} --steps 100 --out ${CMAKE_CURRENT_BINARY_DIR}/runner_bad)
    set_tests_properties("runner: rejects ${name}" PROPERTIES WILL_FAIL ON LABELS runner)
  endforeach()
  add_test(NAME "runner: unknown task name is named" COMMAND ${runner} --env block-stacking --target purple_on_moon
           --out ${CMAKE_CURRENT_BINARY_DIR}/runner_bad)
  set_tests_properties("runner: unknown task name is named" PROPERTIES
    PASS_REGULAR_EXPRESSION "unknown task 'purple_on_moon'" LABELS runner)

  add_test(NAME "runner: resume after a kill reproduces the uninterrupted sweep"
           COMMAND ${CMAKE_COMMAND} -DRUNNER=${runner} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/runner_resume -DKILL=4000
           "-DARGS=--layout umaze --horizon 100 --pool-demos 5 --eval-episodes 2 --jobs 1 --methods mpirl --seeds 1 --steps 6000 --eval-interval 2000 --checkpoint-interval 2000"
           -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/resume.cmake)
  set_tests_properties("runner: resume after a kill reproduces the uninterrupted sweep" PROPERTIES LABELS runner)

  # collect_demos (examples/collect_demos.cpp): writes a demo file, refuses to
  # replace it without --overwrite, replaces it with --overwrite. It is built
  # when HDF5 is (examples/ is configured after tests/, so if(TARGET) cannot
  # see it here).
  if(MPIRL_WITH_HDF5)
    set(collect $<TARGET_FILE:collect_demos>)
    set(collect_file ${CMAKE_CURRENT_BINARY_DIR}/collect_demos.hdf5)
    set(collect_args --env block_stacking --tasks paper --count 2 --out ${collect_file})
    set(collect_wrote "expert success rate: 100\\.0% over 8 episodes.wrote 8 demos \\(4000 steps")
    add_test(NAME "collect_demos: clean" COMMAND ${CMAKE_COMMAND} -E rm -f ${collect_file})
    add_test(NAME "collect_demos: writes a demo file" COMMAND ${collect} ${collect_args})
    add_test(NAME "collect_demos: refuses an existing file" COMMAND ${collect} ${collect_args})
    add_test(NAME "collect_demos: refusal exits non-zero" COMMAND ${collect} ${collect_args})
    add_test(NAME "collect_demos: replaces the file with --overwrite" COMMAND ${collect} ${collect_args} --overwrite)
    set_tests_properties("collect_demos: clean" PROPERTIES FIXTURES_SETUP collect_clean LABELS examples)
    set_tests_properties("collect_demos: writes a demo file" PROPERTIES FIXTURES_REQUIRED collect_clean
                         FIXTURES_SETUP collect_file PASS_REGULAR_EXPRESSION "${collect_wrote}" LABELS examples)
    set_tests_properties("collect_demos: refuses an existing file" PROPERTIES FIXTURES_REQUIRED collect_file
                         PASS_REGULAR_EXPRESSION "collect_demos\\.hdf5' exists. pass --overwrite to replace it" LABELS examples)
    set_tests_properties("collect_demos: refusal exits non-zero" PROPERTIES FIXTURES_REQUIRED collect_file
                         WILL_FAIL ON LABELS examples)
    set_tests_properties("collect_demos: replaces the file with --overwrite" PROPERTIES FIXTURES_REQUIRED collect_file
                         DEPENDS "collect_demos: refuses an existing file;collect_demos: refusal exits non-zero"
                         PASS_REGULAR_EXPRESSION "${collect_wrote}" LABELS examples)
    if(NOT MPIRL_WITH_BOX2D)
      add_test(NAME "collect_demos: Box2D envs are refused without Box2D" COMMAND ${collect} --env tabletop
               --out ${CMAKE_CURRENT_BINARY_DIR}/collect_demos_tabletop.hdf5)
      set_tests_properties("collect_demos: Box2D envs are refused without Box2D" PROPERTIES
        PASS_REGULAR_EXPRESSION "--env tabletop needs Box2D" LABELS examples)
    endif()
  endif()
endif()
