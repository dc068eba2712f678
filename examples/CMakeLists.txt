# Examples built with the project and run by the tests. The external-project
# example (find_package_consumer) is built by test/consumer_test.sh.
foreach(example wall_following reconstruct_log)
  add_executable(${example} ${example}/main.cc)
  target_link_libraries(${example} PRIVATE feeler::feeler)
  target_compile_definitions(${example} PRIVATE FEELER_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(FEELER_MODULE_TARGETS)
    add_dependencies(${example} ${FEELER_MODULE_TARGETS})  # Loaded at run time.
  endif()
endforeach()
