# ROS 1 bags through Debian's rosbag_storage (roslz4 and libbz2 for compressed
# chunks). Its catkin CMake config needs catkin and ament at configure time, so
# the libraries are found directly; the headers (rosbag, roscpp_serialization,
# message packages) are in /usr/include.
foreach(lib rosbag_storage roscpp_serialization rostime console_bridge roslz4 bz2)
  find_library(FEELER_LIB_${lib} ${lib} REQUIRED)
  list(APPEND FEELER_ROSBAG_LIBRARIES ${FEELER_LIB_${lib}})
endforeach()
find_path(FEELER_ROSBAG_INCLUDE_DIR rosbag/bag.h REQUIRED)
set(FEELER_ROSBAG_INCLUDE_DIRS ${FEELER_ROSBAG_INCLUDE_DIR})
# rosbag/bag.h includes pluginlib (for encryption plugins), whose Debian
# packages put their headers one folder deeper: /usr/include/<pkg>/<pkg>/.
foreach(pkg pluginlib class_loader rcpputils rcutils ament_index_cpp)
  find_path(FEELER_INCLUDE_${pkg} ${pkg} PATH_SUFFIXES ${pkg} REQUIRED NO_CACHE
            NO_DEFAULT_PATH PATHS ${FEELER_ROSBAG_INCLUDE_DIR}/${pkg})
  list(APPEND FEELER_ROSBAG_INCLUDE_DIRS ${FEELER_INCLUDE_${pkg}})
endforeach()
