#include "feeler/io/log_source.h"
#include "verb.h"

namespace feeler::cli {

bool ReadLogInfoForVerb(const std::string& log, io::LogInfo* info, std::string* error) {
  bool has_log_yaml = false;
  if (!io::ResolveLogInfo(log, info, &has_log_yaml, error)) return false;
  // Without log.yaml a log directory can still be processed with the defaults.
  if (!has_log_yaml && !io::IsBagPath(log))
    std::cerr << "feeler: warning: " << log
              << "/log.yaml: missing; using the default config\n";
  return true;
}

void AddTopicOptions(CLI::App* cmd, io::BagTopics* topics) {
  cmd->add_option("--topic-haptic", topics->haptic, "std_msgs/String haptic frames")
      ->capture_default_str();
  cmd->add_option("--topic-motor", topics->motor_cmd,
                  "std_msgs/Int32MultiArray motor references")
      ->capture_default_str();
  cmd->add_option("--topic-mocap", topics->mocap, "geometry_msgs/PoseStamped poses")
      ->capture_default_str();
  cmd->add_option("--topic-imu", topics->imu, "sensor_msgs/Imu")->capture_default_str();
  cmd->add_option("--topic-depth", topics->depth, "std_msgs/Float64 depth")
      ->capture_default_str();
}

}  // namespace feeler::cli
