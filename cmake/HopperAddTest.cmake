# hopper_add_test(<name> SOURCES a.cpp [b.cpp ...] LIBS <targets...> [LABELS unit|slow ...] [TIMEOUT s])
#
# One GoogleTest executable registered with ctest under <name>. The shared test main
# (tests/test_main.cpp) prints and honours the seed (HOPPER_TEST_SEED) and installs a log sink.
# Label "unit" marks tests that also run in the sanitizer build (target hopper_check_build builds
# them all); "slow" marks long physics runs.
function(hopper_add_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE hopper_test_main ${T_LIBS} GTest::gtest GTest::gmock)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES
    WORKING_DIRECTORY ${CMAKE_BINARY_DIR}
    ENVIRONMENT "HOPPER_SOURCE_DIR=${CMAKE_SOURCE_DIR};HOPPER_BINARY_DIR=${CMAKE_BINARY_DIR}")
  if(T_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}")
  endif()
  if("unit" IN_LIST T_LABELS)
    set_property(GLOBAL APPEND PROPERTY HOPPER_UNIT_TEST_TARGETS ${name})
  endif()
  if(T_TIMEOUT)
    set_tests_properties(${name} PROPERTIES TIMEOUT ${T_TIMEOUT})
  else()
    set_tests_properties(${name} PROPERTIES TIMEOUT 600)
  endif()
endfunction()

# hopper_test_needs_hopper(<name>): test <name> runs the built `hopper` command. With the
# command built (HOPPER_BUILD_APPS=ON) the test depends on it; in a library-only build
# (-DHOPPER_BUILD_APPS=OFF) the test is registered but disabled, so ctest lists it as not run
# instead of failing.
function(hopper_test_needs_hopper name)
  if(TARGET hopper)
    add_dependencies(${name} hopper)
  else()
    set_tests_properties(${name} PROPERTIES DISABLED TRUE)
  endif()
endfunction()
