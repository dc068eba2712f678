#include "feeler/pipeline/localise_log.h"

#include <chrono>
#include <filesystem>

#include "feeler/io/log_directory.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::pipeline {

bool LocaliseLog(const LocaliseLogOptions& options, LocaliseLogSummary* summary) {
  namespace fs = std::filesystem;
  *summary = LocaliseLogSummary();
  const auto t0 = std::chrono::steady_clock::now();
  std::error_code ec;
  if (!fs::is_directory(options.log_dir, ec)) {
    summary->error = options.log_dir + ": no such log directory";
    return false;
  }
  io::LogInfo info;
  info.directory = options.log_dir;
  io::HapticStream haptic;
  io::MocapStream mocap;
  if (!haptic.Open(info, &summary->error)) return false;
  if (!mocap.Open(info, &summary->error)) return false;
  sensors::HapticDecoder::Options dopt =
      sensors::HapticDecoder::Options::FromConfig(options.config);
  if (!dopt.IsValid(&summary->error)) return false;
  sensors::HapticDecoder decoder(dopt);
  contact::LogLocaliser localiser(options.config, options.on_frame);

  int64_t first_stamp = 0, last_stamp = 0;
  bool any = false;
  auto drain_decoder = [&]() {
    sensors::HapticSample s;
    while (decoder.Pop(&s)) {
      if (!any) first_stamp = s.stamp_ns;
      any = true;
      last_stamp = s.stamp_ns;
      ++summary->decoded;
      localiser.PushHaptic(s);
    }
  };
  io::HapticRow hrow;
  io::MocapRow mrow;
  io::RejectionLog haptic_rejections, mocap_rejections;
  bool have_h = haptic.Next(&hrow, &haptic_rejections);
  bool have_m = mocap.Next(&mrow, &mocap_rejections);
  int64_t rows = 0;
  const sensors::FrameLimits& limits = dopt.limits;
  while (have_h || have_m) {
    if (have_m && (!have_h || mrow.stamp_ns <= hrow.stamp_ns)) {
      localiser.PushMocap(mrow.stamp_ns, mrow.p_WM, mrow.q_WM);
      ++summary->mocap_rows;
      have_m = mocap.Next(&mrow, &mocap_rejections);
      continue;
    }
    ++rows;
    int bad = -1;
    const sensors::FrameError e = decoder.Push(hrow.stamp_ns, hrow.data, &bad);
    if (e != sensors::FrameError::kNone)
      haptic_rejections.Add(sensors::FrameErrorName(e), "haptic.csv", hrow.line, "data",
                            sensors::DescribeFrameError(hrow.data, limits, e, bad));
    drain_decoder();
    if (options.progress && (rows & 0x3FF) == 0 && haptic.reader().file_size() > 0)
      options.progress(double(haptic.reader().bytes_read()) /
                       haptic.reader().file_size());
    have_h = haptic.Next(&hrow, &haptic_rejections);
  }
  std::string finish_error;
  const bool zeroed = decoder.Finish(&finish_error);
  drain_decoder();
  localiser.Finish();
  if (options.progress) options.progress(1.0);
  // Rows the CSV layer rejected never reached the decoder.
  summary->frames_read = rows + (haptic_rejections.total() - decoder.stats().rejected);
  summary->rejections.Merge(haptic_rejections);
  summary->rejections.Merge(mocap_rejections);
  summary->rejected = summary->rejections.total();
  summary->counts = localiser.counts();
  summary->log_seconds = any ? (last_stamp - first_stamp) * 1e-9 : 0.0;
  summary->processing_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!zeroed) {
    summary->error = info.path("haptic.csv") + ": " + finish_error;
    return false;
  }
  if (summary->decoded == 0) {
    summary->error = info.path("haptic.csv") + ": no valid haptic frame";
    return false;
  }
  return true;
}

}  // namespace feeler::pipeline
