#include "feeler/io/log_convert.h"

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "feeler/io/log_writer.h"
#include "io/bag_module.h"

namespace feeler::io {
namespace fs = std::filesystem;

int64_t ConvertSummary::total_written() const {
  int64_t n = 0;
  for (int64_t w : written) n += w;
  return n;
}

std::string ConvertSummary::BriefReport() const {
  std::ostringstream s;
  s << "wrote";
  for (int i = 0; i < kNumLogStreams; ++i)
    s << " " << LogStreamName(static_cast<LogStreamId>(i)) << " " << written[i];
  s << "\n";
  if (rejections.total() > 0) {
    s << "rejected " << rejections.total() << ":";
    for (const auto& [reason, n] : rejections.by_reason()) s << " " << reason << " " << n;
    s << "\n";
    for (const std::string& e : rejections.examples()) s << "  " << e << "\n";
  }
  return s.str();
}

bool WriteBag(const LogInfo& log_dir, const std::string& bag_path,
              const BagTopics& topics, ConvertSummary* summary, std::string* error) {
  *summary = ConvertSummary();
  if (!topics.IsValid(error)) return false;
  std::unique_ptr<LogSource> source = OpenLog(log_dir.directory, topics, error);
  if (!source) return false;
  if (source->is_bag()) {
    *error = log_dir.directory + ": expected a log directory, got a bag";
    return false;
  }
  std::string load_error;
  const internal::BagFunctions* bag = internal::LoadBagFunctions(&load_error);
  if (bag == nullptr) {
    *error = bag_path + ": " + load_error;
    return false;
  }
  if (!bag->write(source.get(), bag_path, topics, summary, error)) return false;
  summary->rejections.Merge(source->rejections());
  return true;
}

bool WriteLogDirectory(LogSource* source, const std::string& dir, ConvertSummary* summary,
                       std::string* error) {
  *summary = ConvertSummary();
  LogInfo info = source->info();
  info.directory = dir;
  if (info.description.empty() && source->is_bag())
    info.description = "converted from " + fs::path(source->path()).filename().string();
  LogWriter::Streams streams;
  streams.mocap = streams.imu = info.setup == "mission";
  // Numbers are written in their shortest exact form: the conversion loses nothing.
  LogWriter writer(LogWriter::Numbers::kShortest);
  if (!writer.Open(dir, info, streams, error)) return false;
  LogEvent e;
  while (source->Next(&e)) {
    if (!writer.Write(e)) break;
  }
  if (!writer.Close(error)) return false;
  summary->written = writer.written();
  summary->rejections.Merge(source->rejections());
  // The ground truth of the source (truth/ beside a bag, or in the log
  // directory) replaces the output's: a truth/ left from another log would
  // evaluate this one against the wrong wall.
  std::error_code ec;
  const fs::path from = (source->is_bag() ? fs::path(source->path()).parent_path()
                                          : fs::path(source->path())) /
                        "truth";
  const fs::path to = fs::path(dir) / "truth";
  if (fs::exists(from, ec) && fs::exists(to, ec) && fs::equivalent(from, to, ec))
    return true;
  fs::remove_all(to, ec);
  if (ec) {
    *error = to.string() + ": cannot remove the old ground truth (" + ec.message() + ")";
    return false;
  }
  if (fs::is_directory(from, ec)) {
    fs::copy(from, to, fs::copy_options::recursive, ec);
    if (ec) {
      *error = to.string() + ": cannot copy the ground truth (" + ec.message() + ")";
      return false;
    }
  }
  return true;
}

}  // namespace feeler::io
