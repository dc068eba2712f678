# feeler_test(NAME SOURCES...): one GoogleTest executable, registered with CTest
# test by test (gtest_discover_tests), linked against the library.
function(feeler_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE feeler::feeler GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    FEELER_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FEELER_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "FEELER_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
