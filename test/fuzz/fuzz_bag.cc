// libFuzzer: the ROS bag reader (validator, rosbag's indexed view, the record
// scanner; uncompressed, lz4 and bz2 chunks). The input is the bag file.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "feeler/io/log_source.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace fs = std::filesystem;
  static const std::string path =
      (fs::temp_directory_path() / ("feeler_fuzz_" + std::to_string(getpid()) + ".bag"))
          .string();
  {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  std::string error;
  auto source = feeler::io::OpenLog(path, feeler::io::BagTopics(), &error);
  if (!source) return 0;
  feeler::io::LogEvent e;
  while (source->Next(&e)) {
  }
  (void)source->rejections().total();
  return 0;
}
