find_package(GTest REQUIRED)
include(GoogleTest)

# All unit tests in one executable: a single link on 2 cores. Each module adds
# its files under test/<module>/.
file(GLOB_RECURSE FEELER_UNIT_TESTS CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
feeler_test(feeler_tests ${FEELER_UNIT_TESTS})
# Test helpers: #include "common/…".
target_include_directories(feeler_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
# The summary.json tests parse the files with nlohmann json.
target_link_libraries(feeler_tests PRIVATE nlohmann_json::nlohmann_json)

add_test(NAME cli_decode
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE:feeler_cli>
          ${PROJECT_SOURCE_DIR})
add_test(NAME cli_identify
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_identify_test.sh $<TARGET_FILE:feeler_cli>
          ${PROJECT_SOURCE_DIR})
add_test(NAME find_package_consumer
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/consumer_test.sh ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})

# The mapping export test reads the files back with PCL's and OctoMap's own
# readers.
target_include_directories(feeler_tests SYSTEM PRIVATE ${PCL_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS})
target_compile_definitions(feeler_tests PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(feeler_tests PRIVATE ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES}
                      ${OCTOMAP_LIBRARIES})
# The bag tests write bags with rosbag directly (bags a recorder would make).
target_include_directories(feeler_tests SYSTEM PRIVATE ${FEELER_ROSBAG_INCLUDE_DIRS})
target_link_libraries(feeler_tests PRIVATE ${FEELER_ROSBAG_LIBRARIES})
if(FEELER_MODULE_TARGETS)
  add_dependencies(feeler_tests ${FEELER_MODULE_TARGETS})  # Loaded by the tests.
endif()
add_test(NAME cli_bag
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/bag_test.sh $<TARGET_FILE:feeler_cli>
          ${PROJECT_SOURCE_DIR})
add_test(NAME cli_reconstruct
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/reconstruct_test.sh $<TARGET_FILE:feeler_cli>
          ${PROJECT_SOURCE_DIR})
if(FEELER_BUILD_EXAMPLES)
  add_test(NAME example_wall_following COMMAND wall_following 40)
  add_test(NAME example_reconstruct_log COMMAND reconstruct_log ${CMAKE_CURRENT_BINARY_DIR}/example_reconstruct)
endif()
add_test(NAME module_graph
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/module_graph_test.sh ${PROJECT_SOURCE_DIR})
# feeler_node with a real rosmaster and rosbag play; skipped (exit 77) when
# ROS or the node is absent.
if(TARGET feeler_node)
  set(FEELER_NODE_PATH $<TARGET_FILE:feeler_node>)
else()
  set(FEELER_NODE_PATH "")
endif()
add_test(NAME ros_node
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/ros/ros_node_test.sh $<TARGET_FILE:feeler_cli>
          "${FEELER_NODE_PATH}" ${PROJECT_SOURCE_DIR})
set_tests_properties(ros_node PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)
# Campaigns: the real verbs through `feeler campaign`, GNU parallel over
# shards, and the Slurm array (generated scripts; a single-node Slurm when the
# daemons can run here).
add_test(NAME cli_campaign
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/campaign_cli_test.sh $<TARGET_FILE:feeler_cli>
          ${PROJECT_SOURCE_DIR})
add_test(NAME campaign_parallel
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/campaign_parallel_test.sh $<TARGET_FILE:feeler_cli>)
add_test(NAME campaign_slurm
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/campaign_slurm_test.sh $<TARGET_FILE:feeler_cli>)
add_test(NAME cli_output
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_output_test.sh $<TARGET_FILE:feeler_cli>
          ${PROJECT_SOURCE_DIR})

# libFuzzer targets (test/fuzz): ON when clang++ links -fsanitize=fuzzer. They
# are built in a separate clang build (build/fuzz) by test/fuzz/run_fuzzers.sh;
# each runs FEELER_FUZZ_SECONDS on its seed corpus. Label `fuzz` (ctest -LE fuzz
# leaves them out).
find_program(FEELER_FUZZ_CXX NAMES clang++ clang++-14)
set(FEELER_FUZZ_DEFAULT OFF)
if(FEELER_FUZZ_CXX)
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/fuzz_probe.cc
       "extern \"C\" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) "
       "{ return 0; }\n")
  execute_process(
    COMMAND ${FEELER_FUZZ_CXX} -fsanitize=fuzzer,address,undefined fuzz_probe.cc -o fuzz_probe
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} RESULT_VARIABLE FEELER_FUZZ_PROBE
    OUTPUT_QUIET ERROR_QUIET)
  if(FEELER_FUZZ_PROBE EQUAL 0)
    set(FEELER_FUZZ_DEFAULT ON)
  endif()
endif()
option(FEELER_BUILD_FUZZERS "Build and run the libFuzzer targets (needs clang)"
       ${FEELER_FUZZ_DEFAULT})
set(FEELER_FUZZ_SECONDS 60 CACHE STRING "Seconds each fuzz target runs under CTest")
if(FEELER_BUILD_FUZZERS)
  set(FEELER_FUZZ_RUN env FEELER_FUZZ_CXX=${FEELER_FUZZ_CXX}
      bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run_fuzzers.sh --build-dir ${PROJECT_BINARY_DIR}/fuzz)
  add_test(NAME fuzz_build COMMAND ${FEELER_FUZZ_RUN} --build-only)
  set_tests_properties(fuzz_build PROPERTIES FIXTURES_SETUP fuzz_targets LABELS fuzz
                       TIMEOUT 3600)
  foreach(t haptic_frame haptic_decoder csv_log bag yaml_config ply)
    add_test(NAME fuzz_${t} COMMAND ${FEELER_FUZZ_RUN} --seconds ${FEELER_FUZZ_SECONDS} ${t})
    set_tests_properties(fuzz_${t} PROPERTIES FIXTURES_REQUIRED fuzz_targets LABELS fuzz
                         TIMEOUT 900)
  endforeach()
endif()
