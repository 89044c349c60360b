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

# Every test has a TIMEOUT, so a hang fails that test instead of stalling the
# suite (the slowest test, SAC on KeyDoor, takes about 30 s in Release).
set(MPIRL_TEST_TIMEOUT 300 CACHE STRING "ctest TIMEOUT (seconds) of every test that sets none of its own")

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
    PROPERTIES LABELS ${layer} TIMEOUT ${MPIRL_TEST_TIMEOUT})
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
mpirl_add_test_layer(experiment)
if(MPIRL_WITH_BOX2D)
  mpirl_add_test_layer(box2d LIBS mpirl::box2d_envs)
endif()

# Every public header compiles on its own (include what you use).
option(MPIRL_HEADER_CHECK "Compile every public header on its own and all together" ON)
file(GLOB_RECURSE mpirl_headers CONFIGURE_DEPENDS RELATIVE ${PROJECT_SOURCE_DIR}/include
  ${PROJECT_SOURCE_DIR}/include/mpirl/*.hpp)
set(header_sources "")
foreach(h IN LISTS mpirl_headers)
  if(h MATCHES "(envs/box2d/|experiment/families/tabletop)" AND NOT MPIRL_WITH_BOX2D)
    continue()
  endif()
  if(h MATCHES "data/(detail/)?hdf5" AND NOT MPIRL_WITH_HDF5)
    continue()
  endif()
  if(h MATCHES "experiment/mpi" AND NOT MPIRL_WITH_MPI)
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
  if((h MATCHES "(envs/box2d/|experiment/families/tabletop)" AND NOT MPIRL_WITH_BOX2D) OR (h MATCHES "data/(detail/)?hdf5" AND NOT MPIRL_WITH_HDF5)
     OR (h MATCHES "experiment/mpi" AND NOT MPIRL_WITH_MPI))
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
  if(MPIRL_WITH_MPI)
    target_link_libraries(mpirl_header_check PRIVATE MPI::MPI_CXX)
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
  # Maze2D's PPO defaults are the exploring preset's; a flag given wins.
  set(maze_ppo "ppo_init_log_std=0;ppo_adaptive_kl=0;ppo_target_kl=0.1;ppo_bc_coef=0.7")
  add_test(NAME "runner: Maze2D sweeps default to the exploring PPO preset" COMMAND ${CMAKE_COMMAND} -DOUT=${sweep}
           "-DEXPECT=${maze_ppo}" -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/check_config.cmake)
  set_tests_properties("runner: Maze2D sweeps default to the exploring PPO preset" PROPERTIES
                       FIXTURES_REQUIRED runner_sweep LABELS runner)
  set(maze_flags ${CMAKE_CURRENT_BINARY_DIR}/runner_maze_flags)
  add_test(NAME "runner: a PPO flag given on Maze2D wins over its default" COMMAND ${CMAKE_COMMAND}
           "-DCMD=${runner}|${runner_tiny}|--methods|bc|--seeds|1|--steps|200|--eval-interval|100|--ppo-bc-coef|0|--ppo-init-log-std|-1|--out|${maze_flags}"
           "-DOUT=${maze_flags}" "-DEXPECT=ppo_bc_coef=0;ppo_init_log_std=-1;ppo_target_kl=0.1;ppo_adaptive_kl=0"
           -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/check_config.cmake)
  set_tests_properties("runner: a PPO flag given on Maze2D wins over its default" PROPERTIES LABELS runner)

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
    add_test(NAME "runner: ${env} sweeps default to the fine-tuning PPO preset" COMMAND ${CMAKE_COMMAND} -DOUT=${dir}
             "-DEXPECT=ppo_init_log_std=-1.6;ppo_adaptive_kl=0.01;ppo_target_kl=0;ppo_bc_coef=0"
             -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/check_config.cmake)
    set_tests_properties("runner: ${env} sweeps default to the fine-tuning PPO preset" PROPERTIES
                         FIXTURES_REQUIRED runner_${env} LABELS runner)
  endforeach()
  # The pool-free sanity families (docs/environments/sanity.md) on their target alone;
  # reacher first trains its SAC expert (about 11 s).
  foreach(env IN ITEMS point-goal key-door reacher)
    set(dir ${CMAKE_CURRENT_BINARY_DIR}/runner_${env})
    add_test(NAME "runner: ${env} sweep" COMMAND ${CMAKE_COMMAND} -E rm -rf ${dir})
    add_test(NAME "runner: ${env} sweep runs" COMMAND ${runner} --env ${env} --no-pool --target-demos 2
             --eval-episodes 2 --final-eval-episodes 10 --jobs 2 --methods bc,gail --seeds 1 --steps 2000
             --eval-interval 1000 --checkpoint-interval 1000 --out ${dir})
    add_test(NAME "runner: ${env} sweep wrote every output" COMMAND ${CMAKE_COMMAND} -DOUT=${dir} "-DMETHODS=bc;gail"
             "-DSEEDS=0" -DPNG=${want_png} -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/check_sweep.cmake)
    set_tests_properties("runner: ${env} sweep" PROPERTIES FIXTURES_SETUP runner_${env}_clean LABELS runner)
    set_tests_properties("runner: ${env} sweep runs" PROPERTIES FIXTURES_REQUIRED runner_${env}_clean
                         FIXTURES_SETUP runner_${env} PASS_REGULAR_EXPRESSION "\\(2 demos\\), pool: none" LABELS runner)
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

  # Bad input fails at once: a clean error exit naming the flag (never an
  # abort), before anything is written. Items of the command are separated by '|'.
  set(flags_out ${CMAKE_CURRENT_BINARY_DIR}/runner_flags)
  function(mpirl_expect_error name cmd regex)
    add_test(NAME "${name}" COMMAND ${CMAKE_COMMAND} "-DCMD=${cmd}" "-DREGEX=${regex}" ${ARGN}
             -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/expect_error.cmake)
  endfunction()
  set(r "${runner}|--layout|umaze|--steps|100|--out|${flags_out}")
  mpirl_expect_error("runner: --jobs 100000 is a clean error" "${r}|--jobs|100000" "--jobs: Value 100000 not in range 0 to 256"
                     -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: empty --methods is refused" "${r}|--methods|<empty>" "--methods: empty list" -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: empty item in --methods is refused" "${r}|--methods|bc,,gail" "--methods: empty item in 'bc,,gail'"
                     -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: empty --pool-tasks is refused" "${r}|--pool-tasks|<empty>" "--pool-tasks: empty list"
                     -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: --first-seed -1 is refused" "${r}|--first-seed|-1" "--first-seed: must be a number >= 0"
                     -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: --first-seed 2^64 is refused" "${r}|--first-seed|18446744073709551616"
                     "--first-seed = 18446744073709551616" -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: --first-seed past the last seed is refused" "${r}|--first-seed|2147483647|--seeds|2"
                     "--first-seed: 2147483647 \\+ 2 seeds exceeds" -DNOT_CREATED=${flags_out})
  # Checked before the --fresh-run names are built from the seeds (that sum overflowed an int).
  mpirl_expect_error("runner: --first-seed past the last seed is refused before --fresh-run"
                     "${r}|--first-seed|2147483647|--seeds|2|--fresh-run|bc/seed0"
                     "--first-seed: 2147483647 \\+ 2 seeds exceeds" -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: --ppo-init-log-std nan is refused" "${r}|--ppo-init-log-std|nan"
                     "--ppo-init-log-std: must be a finite number" -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: --ppo-init-log-std outside the state bounds is refused" "${r}|--ppo-init-log-std|5"
                     "--ppo-init-log-std: with --ppo-log-std-mode state it must lie strictly inside \\(-10, 2\\)"
                     -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: --ppo-deterministic-average 1 is refused at the flag" "${r}|--ppo-deterministic-average|1"
                     "--ppo-deterministic-average: must be a number in \\[0, 1\\), got '1'" -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: a PPO value the library rejects names its flag" "${r}|--ppo-bc-decay|0"
                     "--ppo-bc-decay.*bc_coef_decay.*before any run started" -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: --fresh-run of an unknown run is refused" "${r}|--methods|bc|--fresh-run|bc/seed7"
                     "--fresh-run: no run 'bc/seed7'" -DNOT_CREATED=${flags_out})
  mpirl_expect_error("runner: duplicate --vary-labels are refused" "${r}|--vary|target=1,2|--vary-labels|a,a"
                     "--vary-labels: 'a' is listed twice" -DNOT_CREATED=${flags_out})
  # CLI11 reads a switch's "=value" with std::stoll; its out_of_range must not escape unnamed (found by fuzz_runner).
  mpirl_expect_error("runner: a switch's out-of-range value names the flag"
                     "${r}|--ppo-truncation-bootstrap=18446744073709551616"
                     "cannot read the value of '--ppo-truncation-bootstrap=18446744073709551616'" -DNOT_CREATED=${flags_out})
  # A --vary count too large for an integer was a float-to-integer overflow (found by fuzz_runner).
  mpirl_expect_error("runner: a --vary count beyond any integer is refused" "${r}|--vary|target-demos=1,22147483e47"
                     "--vary target-demos: '22147483e47' is not an integer in \\[1, 1000000000\\]"
                     -DNOT_CREATED=${flags_out})
  set_tests_properties("runner: --jobs 100000 is a clean error" "runner: empty --methods is refused"
    "runner: empty item in --methods is refused" "runner: empty --pool-tasks is refused"
    "runner: --first-seed -1 is refused" "runner: --first-seed 2^64 is refused"
    "runner: --first-seed past the last seed is refused"
    "runner: --first-seed past the last seed is refused before --fresh-run" "runner: --ppo-init-log-std nan is refused"
    "runner: --ppo-init-log-std outside the state bounds is refused"
    "runner: a PPO value the library rejects names its flag" "runner: --fresh-run of an unknown run is refused"
    "runner: duplicate --vary-labels are refused" "runner: a switch's out-of-range value names the flag"
    "runner: a --vary count beyond any integer is refused" PROPERTIES LABELS runner)

  # A thread the runner cannot create (the system's thread limit, simulated
  # by an LD_PRELOAD shim): with none it stops cleanly, with fewer than
  # --jobs it runs on the ones it has. Never std::terminate.
  if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
    add_library(mpirl_thread_limit MODULE runner/thread_limit.cpp)
    target_link_libraries(mpirl_thread_limit PRIVATE ${CMAKE_DL_LIBS})
    set(limited "env|LD_PRELOAD=$<TARGET_FILE:mpirl_thread_limit>")
    set(r2 "${runner}|--layout|umaze|--horizon|100|--pool-demos|5|--eval-episodes|2|--final-eval-episodes|2|--methods|bc|--seeds|2|--steps|2000|--eval-interval|1000|--jobs|2")
    # its own --out: the flag tests beside it check that theirs is never created
    mpirl_expect_error("runner: no worker thread is a clean error"
                       "${limited}|MPIRL_THREAD_LIMIT=0|${r2}|--out|${CMAKE_CURRENT_BINARY_DIR}/runner_no_thread"
                       "cannot start a worker thread .*no run was started")
    add_test(NAME "runner: fewer worker threads: clean" COMMAND ${CMAKE_COMMAND} -E rm -rf ${CMAKE_CURRENT_BINARY_DIR}/runner_threads
             ${CMAKE_CURRENT_BINARY_DIR}/runner_no_thread)
    add_test(NAME "runner: fewer worker threads than --jobs still run the sweep"
             COMMAND env LD_PRELOAD=$<TARGET_FILE:mpirl_thread_limit> MPIRL_THREAD_LIMIT=1
                     ${runner} --layout umaze --horizon 100 --pool-demos 5 --eval-episodes 2 --final-eval-episodes 2
                     --methods bc --seeds 2 --steps 2000 --eval-interval 1000 --jobs 2
                     --out ${CMAKE_CURRENT_BINARY_DIR}/runner_threads)
    set_tests_properties("runner: no worker thread is a clean error"
      "runner: fewer worker threads than --jobs still run the sweep" PROPERTIES LABELS runner)
    # a folder left by an earlier failed run would resume its finished runs and exit 0
    set_tests_properties("runner: no worker thread is a clean error" PROPERTIES FIXTURES_REQUIRED runner_threads_clean)
    set_tests_properties("runner: fewer worker threads: clean" PROPERTIES FIXTURES_SETUP runner_threads_clean LABELS runner)
    set_tests_properties("runner: fewer worker threads than --jobs still run the sweep" PROPERTIES
      FIXTURES_REQUIRED runner_threads_clean
      PASS_REGULAR_EXPRESSION "started 1 of 2 worker threads [^\n]*the sweep runs on 1.*runs 2/2 done"
      FAIL_REGULAR_EXPRESSION "failed:")
  endif()

  set(runner_quick "--layout umaze --horizon 100 --pool-demos 5 --eval-episodes 2 --final-eval-episodes 2 --jobs 1 --seeds 1 --steps 4000 --rollout-steps 1000 --eval-interval 2000 --checkpoint-interval 1000")
  # An --out path with quotes and a shell command runs no command; the PNG claim is honest.
  add_test(NAME "runner: a quoted --out runs no command and claims only written PNGs"
           COMMAND ${CMAKE_COMMAND} -DRUNNER=${runner} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/runner_quote
           "-DARGS=${runner_quick} --methods bc" -DPNG=${want_png} -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/quote_path.cmake)
  set_tests_properties("runner: a quoted --out runs no command and claims only written PNGs" PROPERTIES LABELS runner)
  # One runner per --out: a second one refuses at once, naming the first one's PID.
  find_program(MPIRL_FLOCK flock)
  if(MPIRL_FLOCK)
    add_test(NAME "runner: a locked --out is refused with the holder's PID"
             COMMAND ${CMAKE_COMMAND} -DRUNNER=${runner} -DFLOCK=${MPIRL_FLOCK} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/runner_lock
             "-DARGS=${runner_quick} --methods bc" -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/lock.cmake)
    set_tests_properties("runner: a locked --out is refused with the holder's PID" PROPERTIES LABELS runner)
  else()
    message(STATUS "flock(1) not found: the runner's lock test is skipped")
  endif()
  # A corrupt checkpoint names its file; --fresh-run starts that run over.
  add_test(NAME "runner: a corrupt checkpoint is named and --fresh-run recovers"
           COMMAND ${CMAKE_COMMAND} -DRUNNER=${runner} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/runner_fresh
           "-DARGS=${runner_quick}" -P ${CMAKE_CURRENT_SOURCE_DIR}/runner/fresh_run.cmake)
  set_tests_properties("runner: a corrupt checkpoint is named and --fresh-run recovers" PROPERTIES LABELS runner)

  # A sweep over a user's own environment family (examples/custom_sweep.cpp).
  set(custom_dir ${CMAKE_CURRENT_BINARY_DIR}/custom_sweep)
  add_test(NAME "examples: custom_sweep: clean" COMMAND ${CMAKE_COMMAND} -E rm -rf ${custom_dir})
  add_test(NAME "examples: custom_sweep sweeps a user's own family" COMMAND $<TARGET_FILE:custom_sweep> ${custom_dir} 4000)
  set_tests_properties("examples: custom_sweep: clean" PROPERTIES FIXTURES_SETUP custom_sweep_clean LABELS examples)
  set_tests_properties("examples: custom_sweep sweeps a user's own family" PROPERTIES FIXTURES_REQUIRED custom_sweep_clean
    PASS_REGULAR_EXPRESSION "point-goal: 6 runs.*[|] mpirl [|].*[|] bc [|].*[|] gail [|].*wrote" FAIL_REGULAR_EXPRESSION "failed"
    LABELS examples)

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
    # Bad flags fail at once with a short, clear message.
    set(c "${collect}|--env|block_stacking|--out|${CMAKE_CURRENT_BINARY_DIR}/collect_demos_bad.hdf5")
    mpirl_expect_error("collect_demos: --seed -1 is refused" "${c}|--seed|-1"
                       "--seed: must be an integer in \\[0, 18446744073709551615\\], got '-1'")
    mpirl_expect_error("collect_demos: --seed 2^64 is refused" "${c}|--seed|18446744073709551616"
                       "--seed: must be an integer in \\[0, 18446744073709551615\\], got '18446744073709551616'")
    mpirl_expect_error("collect_demos: --count 0 is refused with a short message" "${c}|--count|0"
                       "--count: must be an integer in \\[1, 1000000\\], got '0'" "-DFORBID=[0-9][0-9][0-9][0-9][0-9][0-9][0-9][0-9]")
    mpirl_expect_error("collect_demos: --noise nan is refused" "${c}|--noise|nan" "--noise: must be a finite number >= 0")
    set_tests_properties("collect_demos: --seed -1 is refused" "collect_demos: --seed 2^64 is refused"
      "collect_demos: --count 0 is refused with a short message" "collect_demos: --noise nan is refused"
      PROPERTIES LABELS examples)
    if(NOT MPIRL_WITH_BOX2D)
      add_test(NAME "collect_demos: Box2D envs are refused without Box2D" COMMAND ${collect} --env tabletop
               --out ${CMAKE_CURRENT_BINARY_DIR}/collect_demos_tabletop.hdf5)
      set_tests_properties("collect_demos: Box2D envs are refused without Box2D" PROPERTIES
        PASS_REGULAR_EXPRESSION "--env tabletop needs Box2D" LABELS examples)
    endif()
  endif()
endif()

# Every test added in this directory without a TIMEOUT of its own gets the
# default, and a lint test checks that none is left without one.
get_property(mpirl_dir_tests DIRECTORY PROPERTY TESTS)
foreach(t IN LISTS mpirl_dir_tests)
  get_test_property("${t}" TIMEOUT t_timeout)
  if(NOT t_timeout)
    set_tests_properties("${t}" PROPERTIES TIMEOUT ${MPIRL_TEST_TIMEOUT})
  endif()
endforeach()
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME "lint: every test has a TIMEOUT"
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_timeouts.py ${CMAKE_CTEST_COMMAND} ${PROJECT_BINARY_DIR})
  set_tests_properties("lint: every test has a TIMEOUT" PROPERTIES TIMEOUT 120 LABELS lint)
  add_test(NAME "lint: headers include only the layers below theirs"
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.py ${PROJECT_SOURCE_DIR})
  set_tests_properties("lint: headers include only the layers below theirs" PROPERTIES TIMEOUT 60 LABELS lint)
else()
  message(STATUS "no Python 3 interpreter: the test-timeout and layering lints are skipped")
endif()

# The runner on MPI (MPIRL_WITH_MPI): 3 ranks on loopback against the local
# runner, the sweep of the MPI acceptance (docs/cluster.md).
if(MPIRL_WITH_MPI AND MPIRL_BUILD_EXAMPLES AND Python3_Interpreter_FOUND)
  set(mpi_check ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/runner/mpi_sweep.py)
  set(mpi_sweep $<TARGET_FILE:run_experiment> ${MPIEXEC_EXECUTABLE})
  set(mpi_flags --env maze2d --methods bc,gail --seeds 3 --steps 20000)
  set(mpi_work ${CMAKE_CURRENT_BINARY_DIR}/mpi_sweeps)
  add_test(NAME "mpi: the reference sweep with --jobs 1"
    COMMAND ${mpi_check} local ${mpi_sweep} ${mpi_work} ${mpi_flags})
  add_test(NAME "mpi: a sweep on 3 ranks writes the files of the same sweep with --jobs 1"
    COMMAND ${mpi_check} same ${mpi_sweep} ${mpi_work} ${mpi_flags})
  add_test(NAME "mpi: a rank killed mid-sweep, the same command again finishes with the same files"
    COMMAND ${mpi_check} kill ${mpi_sweep} ${mpi_work} ${mpi_flags})
  add_test(NAME "mpi: an --out no rank can write to stops the job naming it"
    COMMAND ${mpi_check} unwritable ${mpi_sweep} ${mpi_work} ${mpi_flags})
  set_tests_properties("mpi: the reference sweep with --jobs 1" PROPERTIES FIXTURES_SETUP mpi_reference)
  set_tests_properties("mpi: a sweep on 3 ranks writes the files of the same sweep with --jobs 1"
    "mpi: a rank killed mid-sweep, the same command again finishes with the same files"
    PROPERTIES FIXTURES_REQUIRED mpi_reference)
  set_tests_properties("mpi: the reference sweep with --jobs 1"
    "mpi: a sweep on 3 ranks writes the files of the same sweep with --jobs 1"
    "mpi: a rank killed mid-sweep, the same command again finishes with the same files"
    "mpi: an --out no rank can write to stops the job naming it"
    PROPERTIES LABELS mpi TIMEOUT 900 RUN_SERIAL ON)
endif()
