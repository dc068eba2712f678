#include "feeler/diagnosis/log_data.h"

#include <memory>

#include "feeler/common/error.h"

namespace feeler::diagnosis {

bool LoadLogData(const std::string& path, const io::BagTopics& topics,
                 const config::SystemConfig& config, LogData* data, std::string* error) {
  *data = LogData();
  data->path = path;
  std::unique_ptr<io::LogSource> source = io::OpenLog(path, topics, error);
  if (!source) return false;
  data->info = source->info();
  data->bench = data->info.setup == "bench";
  sensors::HapticDecoder::Options dopt =
      sensors::HapticDecoder::Options::FromConfig(config);
  if (!dopt.IsValid(error)) return false;
  sensors::HapticDecoder decoder(dopt);
  const std::string haptic_name = source->is_bag() ? topics.haptic : "haptic.csv";
  io::RejectionLog frame_rejections;
  auto drain = [&]() {
    sensors::HapticSample s;
    while (decoder.Pop(&s)) data->haptic.push_back(s);
  };
  io::LogEvent ev;
  while (source->Next(&ev)) {
    switch (ev.stream) {
      case io::LogStreamId::kHaptic: {
        ++data->frames_read;
        int bad = -1;
        const sensors::FrameError e =
            decoder.Push(ev.haptic.stamp_ns, ev.haptic.data, &bad);
        if (e != sensors::FrameError::kNone)
          frame_rejections.Add(
              sensors::FrameErrorName(e), haptic_name, ev.haptic.line, "data",
              sensors::DescribeFrameError(ev.haptic.data, dopt.limits, e, bad));
        drain();
        break;
      }
      case io::LogStreamId::kMotorCmd:
        data->commands.push_back(ev.motor_cmd);
        break;
      case io::LogStreamId::kMocap:
        data->mocap.push_back(ev.mocap);
        break;
      case io::LogStreamId::kImu:
        data->imu.push_back(ev.imu);
        break;
      default:
        break;
    }
  }
  std::string finish_error;
  const bool zeroed = decoder.Finish(&finish_error);
  drain();
  data->rejections.Merge(source->rejections());
  data->rejections.Merge(frame_rejections);
  if (data->frames_read == 0) return common::Fail(error, path + ": no haptic frame");
  if (!zeroed)
    return common::Fail(error, path + ": " + haptic_name + ": " + finish_error);
  if (data->haptic.empty())
    return common::Fail(error, path + ": " + haptic_name + ": no valid haptic frame");
  if (data->commands.size() < 2)
    return common::Fail(error, path +
                                   ": fewer than 2 motor commands: the servo cannot be "
                                   "replayed");
  const size_t n_zero =
      std::min(data->haptic.size(), static_cast<size_t>(std::max(1, dopt.bias_samples)));
  double sum = 0.0;
  for (size_t i = 0; i < n_zero; ++i) sum += data->haptic[i].stamp_ns * 1e-9;
  data->zero_stamp_s = sum / n_zero;
  return true;
}

}  // namespace feeler::diagnosis
