# libFuzzer targets, a separate build with clang (test/fuzz/run_fuzzers.sh
# configures and drives it). Only the library sources the targets reach are
# compiled, instrumented with -fsanitize=fuzzer-no-link,address,undefined.
cmake_minimum_required(VERSION 3.16)
project(feeler_fuzz LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer)")
endif()
get_filename_component(FEELER_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
list(APPEND CMAKE_MODULE_PATH ${FEELER_ROOT}/cmake)
include(FeelerRosbag)  # FEELER_ROSBAG_LIBRARIES, FEELER_ROSBAG_INCLUDE_DIRS
# The shared library libfeeler links rosbag's own dependencies indirectly; a
# static core needs them on the command line.
find_library(FUZZ_LIB_cpp_common cpp_common REQUIRED)
find_package(Boost REQUIRED COMPONENTS filesystem)
list(APPEND FEELER_ROSBAG_LIBRARIES ${FUZZ_LIB_cpp_common} Boost::filesystem)

set(FUZZ_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=undefined
               -fno-omit-frame-pointer -g -O1)
add_library(feeler_fuzz_core STATIC
  ${FEELER_ROOT}/src/common/check.cc
  ${FEELER_ROOT}/src/config/resources.cc
  ${FEELER_ROOT}/src/config/yaml_config.cc
  ${FEELER_ROOT}/src/geometry/ply_io.cc
  ${FEELER_ROOT}/src/geometry/triangle_mesh.cc
  ${FEELER_ROOT}/src/io/bag_entry.cc
  ${FEELER_ROOT}/src/io/bag_module.cc
  ${FEELER_ROOT}/src/io/bag_source.cc
  ${FEELER_ROOT}/src/io/bag_writer.cc
  ${FEELER_ROOT}/src/io/csv_reader.cc
  ${FEELER_ROOT}/src/io/log_directory.cc
  ${FEELER_ROOT}/src/io/log_source.cc
  ${FEELER_ROOT}/src/io/rejection_log.cc
  ${FEELER_ROOT}/src/sensors/haptic_decoder.cc
  ${FEELER_ROOT}/src/sensors/haptic_frame.cc)
target_include_directories(feeler_fuzz_core PUBLIC ${FEELER_ROOT}/include
                           PRIVATE ${FEELER_ROOT}/src)
target_include_directories(feeler_fuzz_core SYSTEM PRIVATE ${FEELER_ROSBAG_INCLUDE_DIRS})
target_compile_options(feeler_fuzz_core PUBLIC ${FUZZ_FLAGS} -fsanitize=fuzzer-no-link)
target_compile_definitions(feeler_fuzz_core PRIVATE
  FEELER_SOURCE_DATA_DIR="${FEELER_ROOT}/data"
  FEELER_SOURCE_SCRIPTS_DIR="${FEELER_ROOT}/scripts"
  FEELER_INSTALL_DATA_DIR="/usr/share/feeler")
target_link_libraries(feeler_fuzz_core PUBLIC Eigen3::Eigen yaml-cpp
                      ${FEELER_ROSBAG_LIBRARIES})

set(FEELER_FUZZ_TARGETS haptic_frame haptic_decoder csv_log bag yaml_config ply)
foreach(t ${FEELER_FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_${t}.cc)
  target_link_libraries(fuzz_${t} PRIVATE feeler_fuzz_core)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
