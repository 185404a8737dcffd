# The libraries as a CMake package: install, then build and run a consumer project against it.
# Also the library-only configuration (-DHOPPER_BUILD_APPS=OFF), which must configure cleanly.
add_test(NAME package_consumer_test
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSOURCE_DIR=${CMAKE_SOURCE_DIR}
          -DWORK_DIR=${CMAKE_BINARY_DIR}/package-consumer -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer_test.cmake)
set_tests_properties(package_consumer_test PROPERTIES LABELS package TIMEOUT 600)
add_test(NAME library_only_configure_test
  COMMAND ${CMAKE_COMMAND} -S ${CMAKE_SOURCE_DIR} -B ${CMAKE_BINARY_DIR}/library-only
          -DCMAKE_BUILD_TYPE=Release -DHOPPER_BUILD_APPS=OFF -DHOPPER_BUILD_BENCHMARKS=OFF -DHOPPER_BUILD_TESTS=ON)
set_tests_properties(library_only_configure_test PROPERTIES LABELS package TIMEOUT 300)
