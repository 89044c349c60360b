# libFuzzer targets for the library's trust boundaries (docs/reliability.md,
# "Fuzzing"). The code is compiled with the flags of the configuration (the
# `fuzz` preset: -fsanitize=fuzzer-no-link,address,undefined); the targets
# alone link libFuzzer's main with -fsanitize=fuzzer.
function(mpirl_add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} mpirl_dev_flags)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

mpirl_add_fuzzer(fuzz_archive mpirl::mpirl)
mpirl_add_fuzzer(fuzz_agents mpirl::mpirl)

# The runner's command line: examples/run_experiment.cpp without its main.
mpirl_add_fuzzer(fuzz_runner mpirl::mpirl)
if(MPIRL_WITH_BOX2D)
  target_link_libraries(fuzz_runner PRIVATE mpirl::box2d_envs)
  target_compile_definitions(fuzz_runner PRIVATE MPIRL_EXAMPLE_HAS_BOX2D=1)
endif()

if(MPIRL_WITH_HDF5)
  mpirl_add_fuzzer(fuzz_demos mpirl::hdf5)
  # Regenerates the seed corpora: mpirl_fuzz_make_corpus tests/fuzz/corpus
  add_executable(mpirl_fuzz_make_corpus make_corpus.cpp)
  target_link_libraries(mpirl_fuzz_make_corpus PRIVATE mpirl::hdf5 mpirl_dev_flags)
else()
  message(WARNING "MPIRL_BUILD_FUZZERS: no HDF5, so no fuzz_demos and no corpus generator")
endif()
