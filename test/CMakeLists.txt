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
