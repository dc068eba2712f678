#include "feeler/pipeline/localise_log.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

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
  // Offline, a frame can wait for the next: the spike gate is on.
  dopt.spike_threshold =
      options.config.decoder.spike_fraction * options.config.sensors.ft.range;
  if (!dopt.IsValid(&summary->error)) return false;
  sensors::HapticDecoder decoder(dopt);
  contact::LogLocaliser localiser(options.config, options.on_frame, options.pose_source);
  localiser.SetBaseVelocityKnown(options.base_velocity_known);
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
  int64_t first_ns[io::kNumLogStreams] = {}, last_ns[io::kNumLogStreams] = {};
  bool seen[io::kNumLogStreams] = {};
  int64_t previous_haptic_ns = 0;
  const double ft_rate_hz = options.config.sensors.ft.rate_hz;
  while (source->Next(&ev)) {
    const int k = static_cast<int>(ev.stream);
    if (!seen[k]) first_ns[k] = ev.stamp_ns;
    seen[k] = true;
    last_ns[k] = ev.stamp_ns;
    if (ev.stream == io::LogStreamId::kMocap) {
      localiser.PushMocap(ev.mocap.stamp_ns, ev.mocap.p_WM, ev.mocap.q_WM);
      ++summary->mocap_rows;
    } else if (ev.stream == io::LogStreamId::kImu) {
      localiser.PushGyro(ev.imu.stamp_ns, ev.imu.w_B);
    } else if (ev.stream == io::LogStreamId::kHaptic) {
      ++summary->frames_read;
      if (summary->frames_read > 1) {
        // In double: stamps are user input, their difference may not fit int64.
        const double periods =
            (double(ev.stamp_ns) - double(previous_haptic_ns)) * 1e-9 * ft_rate_hz;
        if (periods > 1.5)
          summary->frames_missing +=
              static_cast<int64_t>(std::min(periods, 1e12) + 0.5) - 1;
      }
      previous_haptic_ns = ev.stamp_ns;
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
  summary->ft_spikes = decoder.stats().spikes;
  summary->resets = decoder.stats().resets;
  summary->rezeroes = decoder.stats().rezeroes;
  const int h = static_cast<int>(io::LogStreamId::kHaptic);
  const double max_offset_s = options.config.sensors.max_stream_offset_s;
  for (int k = 0; k < io::kNumLogStreams; ++k) {
    if (k == h || !seen[k] || !seen[h]) continue;
    const double d_first = (double(first_ns[k]) - double(first_ns[h])) * 1e-9;
    const double d_last = (double(last_ns[k]) - double(last_ns[h])) * 1e-9;
    const char* name = io::LogStreamName(static_cast<io::LogStreamId>(k));
    char text[256];
    if (std::abs(d_first) > max_offset_s && std::abs(d_last) > max_offset_s &&
        (d_first > 0) == (d_last > 0)) {
      std::snprintf(text, sizeof(text),
                    "%s stamps are offset from the haptic stamps by %+.3f s (start "
                    "%+.3f s, end %+.3f s): a clock offset between the streams?",
                    name, 0.5 * (d_first + d_last), d_first, d_last);
      summary->warnings.push_back(text);
    } else if (std::abs(d_last - d_first) > max_offset_s &&
               std::abs(d_first) <= max_offset_s) {
      std::snprintf(text, sizeof(text),
                    "%s stamps end %+.3f s from the haptic stamps' end, while they "
                    "start together: a clock jump in one stream, or one cut short?",
                    name, d_last);
      summary->warnings.push_back(text);
    }
  }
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
