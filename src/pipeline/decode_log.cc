#include "feeler/pipeline/decode_log.h"

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "feeler/config/yaml_config.h"
#include "feeler/io/csv_writer.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::pipeline {
namespace fs = std::filesystem;

bool ResolveConfig(const io::LogInfo& info, const std::string& config_path,
                   const std::vector<std::string>& overrides,
                   config::SystemConfig* config, std::string* error) {
  *config = config::SystemConfig();
  if (!config_path.empty()) {
    if (!config::LoadSystemConfig(config_path, config, error)) return false;
  } else if (info.config_inline) {
    if (!config::ParseSystemConfig(info.config, info.path("log.yaml") + " (config)",
                                   config, error))
      return false;
  } else if (!info.config.empty()) {
    fs::path p = info.config;
    if (p.is_relative()) p = fs::path(info.directory) / p;
    std::error_code ec;
    if (!fs::exists(p, ec)) {
      // A name of a shipped config, as written by tools that only name it.
      const std::string def = config::DefaultConfigPath();
      const fs::path shipped = fs::path(def).parent_path() / info.config;
      if (!def.empty() && fs::exists(shipped, ec)) p = shipped;
    }
    if (!config::LoadSystemConfig(p.string(), config, error)) return false;
  } else {
    const std::string def = config::DefaultConfigPath();
    if (!def.empty() && !config::LoadSystemConfig(def, config, error)) return false;
  }
  config->medium = info.medium;
  return config::ApplyOverrides(overrides, config, error);
}

std::string DecodeLogSummary::BriefReport() const {
  std::ostringstream s;
  s << "frames read " << frames_read << ", decoded " << decoded << ", rejected "
    << rejected;
  if (resets) s << ", reset flags " << resets;
  s << "\n";
  for (const auto& [reason, n] : rejections.by_reason())
    s << "  rejected " << reason << ": " << n << "\n";
  for (const auto& e : rejections.examples()) s << "  " << e << "\n";
  if (rejections.total() > static_cast<int64_t>(rejections.examples().size()))
    s << "  (" << rejections.total() - rejections.examples().size()
      << " more rejections not listed)\n";
  return s.str();
}

bool DecodeLog(const DecodeLogOptions& options, DecodeLogSummary* summary) {
  *summary = DecodeLogSummary();
  io::LogInfo info;
  std::error_code ec;
  if (!fs::is_directory(options.log_dir, ec)) {
    summary->error = options.log_dir + ": no such log directory";
    return false;
  }
  // log.yaml is informative here; a log directory without one still decodes.
  info.directory = options.log_dir;
  io::HapticStream stream;
  if (!stream.Open(info, &summary->error)) return false;

  sensors::HapticDecoder::Options dopt =
      sensors::HapticDecoder::Options::FromConfig(options.config);
  if (!dopt.IsValid(&summary->error)) return false;
  sensors::HapticDecoder decoder(dopt);

  if (options.output_csv.empty() && !options.sink) {
    summary->error = "DecodeLog: no output file and no sink";
    return false;
  }
  io::CsvWriter out;
  if (!options.output_csv.empty() &&
      !out.Open(options.output_csv, "stamp_ns,fx,fy,fz,mx,my,mz,theta1,theta2,reset",
                &summary->error))
    return false;
  // 10 significant digits: far below the frame's quantisation.
  auto write_ready = [&]() {
    sensors::HapticSample s;
    while (decoder.Pop(&s)) {
      ++summary->decoded;
      if (options.sink) options.sink(s);
      if (!out.is_open()) continue;
      out.Int(s.stamp_ns);
      for (int i = 0; i < 6; ++i) out.General(s.wrench_A[i], 10);
      out.General(s.theta1, 10).General(s.theta2, 10).Int(s.reset ? 1 : 0).EndRow();
    }
  };

  const sensors::FrameLimits& limits = dopt.limits;
  io::HapticRow row;
  int64_t rows = 0;
  while (stream.Next(&row, &summary->rejections)) {
    ++rows;
    int bad = -1;
    const sensors::FrameError e = decoder.Push(row.stamp_ns, row.data, &bad);
    if (e != sensors::FrameError::kNone) {
      summary->rejections.Add(sensors::FrameErrorName(e), "haptic.csv", row.line, "data",
                              sensors::DescribeFrameError(row.data, limits, e, bad));
    }
    write_ready();
    if (options.progress && (rows & 0xFFFF) == 0 && stream.reader().file_size() > 0)
      options.progress(double(stream.reader().bytes_read()) /
                       stream.reader().file_size());
  }
  std::string finish_error;
  const bool zeroed = decoder.Finish(&finish_error);
  write_ready();
  if (out.is_open() && !out.Close(&summary->error)) return false;
  if (options.progress) options.progress(1.0);

  summary->rejected = summary->rejections.total();
  summary->frames_read = rows + (summary->rejected - decoder.stats().rejected);
  summary->resets = decoder.stats().resets;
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
