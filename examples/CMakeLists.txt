# Each examples/*.cpp is one program. Programs that need an optional
# dependency say so in their first line: "// needs: box2d" or "// needs: hdf5"
# (or "// needs: hdf5, box2d"); "// optional: box2d" builds the program either
# way, and both combine as "// needs: hdf5; optional: box2d". The needs list
# ends at the first ';', so "optional: box2d" after it is not a need.
file(GLOB example_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src IN LISTS example_sources)
  get_filename_component(name ${src} NAME_WE)
  file(STRINGS ${src} first_line LIMIT_COUNT 1)
  set(libs mpirl::mpirl)
  if(first_line MATCHES "needs:[^;]*box2d")
    if(NOT MPIRL_WITH_BOX2D)
      continue()
    endif()
    list(APPEND libs mpirl::box2d_envs)
  endif()
  if(first_line MATCHES "needs:[^;]*hdf5")
    if(NOT MPIRL_WITH_HDF5)
      continue()
    endif()
    list(APPEND libs mpirl::hdf5)
  endif()
  add_executable(${name} ${src})
  # "// optional: box2d": built either way, with the Box2D parts when available.
  if(first_line MATCHES "optional:.*box2d" AND MPIRL_WITH_BOX2D)
    list(APPEND libs mpirl::box2d_envs)
    target_compile_definitions(${name} PRIVATE MPIRL_EXAMPLE_HAS_BOX2D=1)
  endif()
  target_link_libraries(${name} PRIVATE ${libs} mpirl_dev_flags)
endforeach()

# Built with MPI: `mpirun -np N run_experiment ...` spreads a sweep over the ranks.
if(MPIRL_WITH_MPI AND TARGET run_experiment)
  target_link_libraries(run_experiment PRIVATE MPI::MPI_CXX)
  target_compile_definitions(run_experiment PRIVATE MPIRL_WITH_MPI=1)
endif()
