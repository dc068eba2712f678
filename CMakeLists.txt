cmake_minimum_required(VERSION 3.16)
project(feeler VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(BUILD_SHARED_LIBS "Build feeler as a shared library" ON)
option(FEELER_BUILD_TESTS "Build the test suite" ON)
option(FEELER_BUILD_BENCHMARKS "Build the benchmarks" ON)
option(FEELER_BUILD_EXAMPLES "Build the examples" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(FeelerHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 QUIET)
find_package(Ceres 2.0 REQUIRED)
# Debian's VTK (an optional dependency of PCL's io and surface) links MPI::MPI_C
# but does not look for it (FindMPI needs the C language).
find_package(MPI QUIET COMPONENTS C)
find_package(PCL 1.10 REQUIRED COMPONENTS common kdtree search features surface io filters)
find_package(octomap REQUIRED)
include(FeelerRosbag)  # FEELER_ROSBAG_LIBRARIES, FEELER_ROSBAG_INCLUDE_DIRS

# ---------------------------------------------------------------- library
# One library; every module is a folder of src/ (see README, "Layout"). Heavy
# third-party headers (Ceres, PCL, OctoMap, yaml-cpp, nlohmann json) stay inside
# src/.
file(GLOB_RECURSE FEELER_SOURCES CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
list(FILTER FEELER_SOURCES EXCLUDE REGEX ".*/src/cli/.*")
list(FILTER FEELER_SOURCES EXCLUDE REGEX ".*/src/ros/.*")
# The ROS bag reader and writer (src/io/bag_module.h): in a shared build a
# module of their own, loaded on the first bag, so that a process that reads
# no bag does not load rosbag and its dependencies.
set(FEELER_BAG_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/io/bag_entry.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/io/bag_source.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/io/bag_writer.cc)
list(REMOVE_ITEM FEELER_SOURCES ${FEELER_BAG_SOURCES})
# Likewise the PCL side of the wall map (src/mapping/surface_module.h), loaded
# on first use or in the background.
set(FEELER_SURFACE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/mapping/pcl_cloud.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/mapping/surface_entry.cc)
list(REMOVE_ITEM FEELER_SOURCES ${FEELER_SURFACE_SOURCES})
# And the sources that call Ceres' solver (src/estimation/solver_module.cc):
# on x86-64 a module that libfeeler's generated stubs load on the first call,
# so that a process that solves nothing does not load Ceres and its chain.
set(FEELER_SOLVER_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/estimation/batch_smoother.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/estimation/calibration.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/estimation/factor_check.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/estimation/marginalization.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/estimation/window_estimator.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/ident/rod_fit.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/src/ident/tf_fit.cc)
list(REMOVE_ITEM FEELER_SOURCES ${FEELER_SOLVER_SOURCES})
set(FEELER_SOLVER_STUBS OFF)
if(BUILD_SHARED_LIBS AND CMAKE_NM AND CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set(FEELER_SOLVER_STUBS ON)
endif()

add_library(feeler ${FEELER_SOURCES})
add_library(feeler::feeler ALIAS feeler)
target_include_directories(feeler PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_include_directories(feeler PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(feeler
  PUBLIC Eigen3::Eigen
  PRIVATE yaml-cpp nlohmann_json::nlohmann_json Ceres::ceres ${PCL_LIBRARIES}
          ${OCTOMAP_LIBRARIES} ${FEELER_ROSBAG_LIBRARIES})
# PCL and rosbag are linked for their usage requirements (flags, include
# directories) only: their code is in the modules below, and --as-needed keeps
# their libraries out of libfeeler's dependencies.
target_link_options(feeler PRIVATE LINKER:--as-needed)
# Calls between libfeeler's own functions bind inside the library at link
# time: no PLT entry to resolve on the first call (about 1 400 lazily bound
# slots) and no symbol search through the executable and every library
# before it. Data (function-local statics, typeinfo) stays shared with the
# executables; the solver stubs are libfeeler's own functions either way.
if(BUILD_SHARED_LIBS)
  target_link_options(feeler PRIVATE LINKER:-Bsymbolic-functions)
endif()
target_include_directories(feeler SYSTEM PRIVATE ${PCL_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS}
                           ${FEELER_ROSBAG_INCLUDE_DIRS})
target_compile_definitions(feeler PRIVATE ${PCL_DEFINITIONS})
target_compile_options(feeler PRIVATE -Wall -Wextra)
set_target_properties(feeler PROPERTIES
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
# Shipped files: the source tree first, then the install tree (config/resources.h).
target_compile_definitions(feeler PRIVATE
  FEELER_SOURCE_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
  FEELER_SOURCE_SCRIPTS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/scripts"
  FEELER_INSTALL_DATA_DIR="${CMAKE_INSTALL_FULL_DATADIR}/feeler")

# The modules: libfeeler_<name>.so beside libfeeler, loaded through
# src/common/load_module.h by their loader (which gets the file name as
# FEELER_<NAME>_MODULE_FILE). A static build compiles their sources into the
# library.
set(FEELER_bag_MODULE_SOURCES ${FEELER_BAG_SOURCES})
set(FEELER_bag_MODULE_LOADER io/bag_module.cc)
set(FEELER_bag_MODULE_LIBRARIES ${FEELER_ROSBAG_LIBRARIES})
set(FEELER_bag_MODULE_INCLUDE_DIRS ${FEELER_ROSBAG_INCLUDE_DIRS})
set(FEELER_surface_MODULE_SOURCES ${FEELER_SURFACE_SOURCES})
set(FEELER_surface_MODULE_LOADER mapping/surface_module.cc)
set(FEELER_surface_MODULE_LIBRARIES ${PCL_LIBRARIES})
set(FEELER_surface_MODULE_INCLUDE_DIRS ${PCL_INCLUDE_DIRS})
set(FEELER_surface_MODULE_DEFINITIONS ${PCL_DEFINITIONS})
set(FEELER_MODULE_TARGETS)
foreach(module bag surface)
  string(TOUPPER ${module} MODULE)
  if(BUILD_SHARED_LIBS)
    set(target feeler_${module})
    add_library(${target} MODULE ${FEELER_${module}_MODULE_SOURCES})
    target_link_libraries(${target} PRIVATE feeler ${FEELER_${module}_MODULE_LIBRARIES})
    target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
    target_compile_options(${target} PRIVATE -Wall -Wextra)
    set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/src/${FEELER_${module}_MODULE_LOADER}
      APPEND PROPERTY COMPILE_DEFINITIONS
      FEELER_${MODULE}_MODULE_FILE="$<TARGET_FILE_NAME:${target}>")
    install(TARGETS ${target} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
    list(APPEND FEELER_MODULE_TARGETS ${target})
  else()
    set(target feeler)
    target_sources(feeler PRIVATE ${FEELER_${module}_MODULE_SOURCES})
    target_link_libraries(feeler PRIVATE ${FEELER_${module}_MODULE_LIBRARIES})
  endif()
  target_include_directories(${target} SYSTEM PRIVATE ${FEELER_${module}_MODULE_INCLUDE_DIRS})
  target_compile_definitions(${target} PRIVATE ${FEELER_${module}_MODULE_DEFINITIONS})
endforeach()
target_link_libraries(feeler PRIVATE ${CMAKE_DL_LIBS})

# The solver module: its objects are compiled once, the stubs generated from
# them go into libfeeler, and the module links them with Ceres. libfeeler
# keeps Ceres for its headers (ceres::Jet), and --as-needed leaves the
# library out of its dependencies.
if(FEELER_SOLVER_STUBS)
  add_library(feeler_solver_objects OBJECT ${FEELER_SOLVER_SOURCES})
  set_target_properties(feeler_solver_objects PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_include_directories(feeler_solver_objects PRIVATE
    ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(feeler_solver_objects PRIVATE Eigen3::Eigen yaml-cpp
                        nlohmann_json::nlohmann_json Ceres::ceres)
  # The same flags as libfeeler's own sources (-fPIC twice, as PCL adds it): the
  # objects are the same and ccache finds them.
  target_compile_options(feeler_solver_objects PRIVATE -Wall -Wextra -fPIC)
  set(FEELER_SOLVER_STUBS_FILE ${CMAKE_CURRENT_BINARY_DIR}/solver_stubs.c)
  add_custom_command(OUTPUT ${FEELER_SOLVER_STUBS_FILE}
    COMMAND ${CMAKE_COMMAND} -DNM=${CMAKE_NM} -DOUT=${FEELER_SOLVER_STUBS_FILE}
            "-DOBJECTS=$<TARGET_OBJECTS:feeler_solver_objects>"
            -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/FeelerSolverStubs.cmake
    DEPENDS $<TARGET_OBJECTS:feeler_solver_objects>
            ${CMAKE_CURRENT_SOURCE_DIR}/cmake/FeelerSolverStubs.cmake
    COMMENT "Generating the solver module's stubs" VERBATIM)
  target_sources(feeler PRIVATE ${FEELER_SOLVER_STUBS_FILE})
  add_dependencies(feeler feeler_solver_objects)
  add_library(feeler_solver MODULE $<TARGET_OBJECTS:feeler_solver_objects>)
  target_link_libraries(feeler_solver PRIVATE feeler Ceres::ceres)
  # The module's calls to its own functions stay in it (not through the stubs).
  target_link_options(feeler_solver PRIVATE LINKER:-Bsymbolic-functions)
  set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/src/estimation/solver_module.cc
    APPEND PROPERTY COMPILE_DEFINITIONS
    FEELER_SOLVER_MODULE_FILE="$<TARGET_FILE_NAME:feeler_solver>")
  install(TARGETS feeler_solver LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  list(APPEND FEELER_MODULE_TARGETS feeler_solver)
else()
  target_sources(feeler PRIVATE ${FEELER_SOLVER_SOURCES})
endif()
# The surface module compiles PCL's kd-tree templates itself: --as-needed
# leaves out the PCL libraries it then does not call (their loading cost).
if(TARGET feeler_surface)
  target_link_options(feeler_surface PRIVATE LINKER:--as-needed)
endif()

# ---------------------------------------------------------------- CLI
file(GLOB FEELER_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/cli/*.cc)
add_executable(feeler_cli ${FEELER_CLI_SOURCES})
set_target_properties(feeler_cli PROPERTIES OUTPUT_NAME feeler)
target_link_libraries(feeler_cli PRIVATE feeler::feeler)
if(FEELER_MODULE_TARGETS)
  add_dependencies(feeler_cli ${FEELER_MODULE_TARGETS})
endif()

if(TARGET CLI11::CLI11)
  target_link_libraries(feeler_cli PRIVATE CLI11::CLI11)
endif()

# ---------------------------------------------------------------- ROS node
# feeler_node (src/ros/) when roscpp and the message headers are there. As for
# rosbag_storage, Debian's catkin configs are bypassed: libraries found
# directly.
option(FEELER_BUILD_ROS_NODE "Build feeler_node when ROS 1 (roscpp) is found" ON)
set(FEELER_ROS_FOUND FALSE)
if(FEELER_BUILD_ROS_NODE)
  set(FEELER_ROS_FOUND TRUE)
  foreach(lib roscpp rosconsole roscpp_serialization rostime xmlrpcpp cpp_common)
    find_library(FEELER_ROSLIB_${lib} ${lib})
    if(NOT FEELER_ROSLIB_${lib})
      set(FEELER_ROS_FOUND FALSE)
    endif()
    list(APPEND FEELER_ROSCPP_LIBRARIES ${FEELER_ROSLIB_${lib}})
  endforeach()
  foreach(header ros/ros.h sensor_msgs/PointCloud2.h geometry_msgs/PoseWithCovarianceStamped.h
          visualization_msgs/MarkerArray.h diagnostic_msgs/DiagnosticArray.h
          std_srvs/Trigger.h std_msgs/String.h sensor_msgs/Imu.h)
    string(MAKE_C_IDENTIFIER ${header} header_id)
    find_path(FEELER_ROSINC_${header_id} ${header})
    if(NOT FEELER_ROSINC_${header_id})
      set(FEELER_ROS_FOUND FALSE)
    endif()
  endforeach()
  find_package(Boost QUIET COMPONENTS system thread chrono)
  if(NOT Boost_FOUND)
    set(FEELER_ROS_FOUND FALSE)
  endif()
  if(FEELER_ROS_FOUND)
    add_executable(feeler_node src/ros/feeler_node.cc)
    target_include_directories(feeler_node SYSTEM PRIVATE ${FEELER_ROSINC_ros_ros_h})
    target_link_libraries(feeler_node PRIVATE feeler::feeler ${FEELER_ROSCPP_LIBRARIES}
                          Boost::system Boost::thread Boost::chrono pthread)
    target_compile_options(feeler_node PRIVATE -Wall -Wextra)
    if(FEELER_MODULE_TARGETS)
      add_dependencies(feeler_node ${FEELER_MODULE_TARGETS})  # Loaded at run time.
    endif()
    install(TARGETS feeler_node RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
    install(DIRECTORY launch DESTINATION ${CMAKE_INSTALL_DATADIR}/feeler)
    message(STATUS "feeler_node: ROS 1 found, building the node")
  else()
    message(STATUS "feeler_node: ROS 1 (roscpp and message headers) not found, not built")
  endif()
endif()

# ---------------------------------------------------------------- install
install(TARGETS feeler feeler_cli EXPORT feelerTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/feeler DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY data/config data/walls data/scenarios
        DESTINATION ${CMAKE_INSTALL_DATADIR}/feeler)
install(PROGRAMS scripts/plot_bode.py scripts/report.py
        DESTINATION ${CMAKE_INSTALL_DATADIR}/feeler/scripts)
install(EXPORT feelerTargets NAMESPACE feeler::
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/feeler)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/feelerConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/feelerConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/feeler)
write_basic_package_version_file(
  ${CMAKE_CURRENT_BINARY_DIR}/feelerConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/feelerConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/feelerConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/feeler)

# ---------------------------------------------------------------- tests
if(FEELER_BUILD_TESTS)
  enable_testing()
  add_subdirectory(test)
endif()
if(FEELER_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(FEELER_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
