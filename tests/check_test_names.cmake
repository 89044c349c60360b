# Fails if a Catch2 test case name contains a semicolon: catch_discover_tests
# would split it into several ctest entries that run nothing, so the real
# test would silently never run under ctest.
file(GLOB_RECURSE sources "${DIR}/*.cpp")
set(bad "")
foreach(src IN LISTS sources)
  file(STRINGS "${src}" lines REGEX "TEST_CASE\\(\"[^\"]*;")
  if(lines)
    list(APPEND bad "${src}")
  endif()
endforeach()
if(bad)
  message(FATAL_ERROR "test case names with ';' (rename them): ${bad}")
endif()
