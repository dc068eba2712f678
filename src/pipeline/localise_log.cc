#include "feeler/pipeline/localise_log.h"

#include <chrono>

#include "feeler/common/stamp.h"
#include "feeler/io/log_source.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::pipeline {

bool LocaliseLog(const LocaliseLogOptions& options, LocaliseLogSummary* summary) {
  *summary = LocaliseLogSummary();
  const auto t0 = std::chrono::steady_clock::now();
  std::unique_ptr<io::LogSource> source =
      io::OpenLog(options.log_dir, options.topics, &summary->error);
  if (!source) return false;
  sensors::HapticDecoder::Options dopt =
      sensors::HapticDecoder::Options::FromConfig(options.config);
  if (!dopt.IsValid(&summary->error)) return false;
  sensors::HapticDecoder decoder(dopt);
  contact::LogLocaliser localiser(options.config, options.on_frame, options.pose_source);
  const std::string haptic_name = source->is_bag() ? options.topics.haptic : "haptic.csv";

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
  io::RejectionLog frame_rejections;
  const sensors::FrameLimits& limits = dopt.limits;
  io::LogEvent ev;
  int64_t events = 0;
  while (source->Next(&ev)) {
    if (ev.stream == io::LogStreamId::kMocap) {
      localiser.PushMocap(ev.mocap.stamp_ns, ev.mocap.p_WM, ev.mocap.q_WM);
      ++summary->mocap_rows;
    } else if (ev.stream == io::LogStreamId::kHaptic) {
      ++summary->frames_read;
      int bad = -1;
      const sensors::FrameError e =
          decoder.Push(ev.haptic.stamp_ns, ev.haptic.data, &bad);
      if (e != sensors::FrameError::kNone)
        frame_rejections.Add(sensors::FrameErrorName(e), haptic_name, ev.haptic.line,
                             "data",
                             sensors::DescribeFrameError(ev.haptic.data, limits, e, bad));
      drain_decoder();
    }
    if (options.progress && (++events & 0x3FF) == 0) options.progress(source->progress());
  }
  std::string finish_error;
  const bool zeroed = decoder.Finish(&finish_error);
  drain_decoder();
  localiser.Finish();
  if (options.progress) options.progress(1.0);
  summary->rejections.Merge(source->rejections());
  summary->rejections.Merge(frame_rejections);
  summary->rejected = summary->rejections.total();
  summary->counts = localiser.counts();
  summary->log_seconds = any ? common::StampDiffSeconds(last_stamp, first_stamp) : 0.0;
  summary->processing_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (summary->frames_read == 0 || !zeroed) {
    summary->error = options.log_dir + ": " +
                     (summary->frames_read == 0 ? std::string("no haptic frame")
                                                : haptic_name + ": " + finish_error);
    return false;
  }
  if (summary->decoded == 0) {
    summary->error = options.log_dir + ": " + haptic_name + ": no valid haptic frame";
    return false;
  }
  if (summary->mocap_rows == 0) {
    summary->error =
        options.log_dir + ": no motion-capture pose (" +
        (source->is_bag() ? options.topics.mocap : std::string("mocap.csv")) +
        "): the contacts cannot be placed";
    return false;
  }
  return true;
}

}  // namespace feeler::pipeline
