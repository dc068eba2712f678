// libFuzzer: the CSV row parsers of a log directory. The first byte picks the
// file the rest of the input becomes (haptic, motor_cmd, mocap, imu, depth);
// the other files are valid; the log is then read through io::OpenLog.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "feeler/io/log_source.h"

namespace {
namespace fs = std::filesystem;

const char* const kFiles[] = {"haptic.csv", "motor_cmd.csv", "mocap.csv", "imu.csv",
                              "depth.csv"};
const char* const kValid[] = {
    "stamp_ns,data\n1000000,250000250000250000250000250000250000304830480\n",
    "stamp_ns,ticks1,ticks2\n1000000,2048,2048\n",
    "stamp_ns,x,y,z,qx,qy,qz,qw\n1000000,0,0,0,0,0,0,1\n",
    "stamp_ns,wx,wy,wz,ax,ay,az\n1000000,0,0,0,0,0,9.81\n",
    "stamp_ns,depth_m\n1000000,0.5\n"};

const fs::path& Dir() {
  static const fs::path dir = [] {
    fs::path d =
        fs::temp_directory_path() / ("feeler_fuzz_csv_" + std::to_string(getpid()));
    fs::create_directories(d);
    std::ofstream(d / "log.yaml")
        << "format_version: 1\nsetup: mission\nmedium: water\ndescription: fuzz\n";
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const int which = data[0] % 5;
  for (int i = 0; i < 5; ++i) {
    std::ofstream f(Dir() / kFiles[i], std::ios::binary | std::ios::trunc);
    if (i == which)
      f.write(reinterpret_cast<const char*>(data + 1),
              static_cast<std::streamsize>(size - 1));
    else
      f << kValid[i];
  }
  std::string error;
  auto source = feeler::io::OpenLog(Dir().string(), feeler::io::BagTopics(), &error);
  if (!source) return 0;
  feeler::io::LogEvent e;
  while (source->Next(&e)) {
  }
  (void)source->rejections().total();
  return 0;
}
