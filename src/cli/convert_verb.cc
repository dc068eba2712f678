// `feeler convert IN OUT`: log directory ↔ ROS 1 bag (by the `.bag` extension).
#include <filesystem>

#include "feeler/io/log_convert.h"
#include "feeler/io/log_source.h"
#include "verb.h"

namespace feeler::cli {
namespace {

struct ConvertArgs {
  std::string input, output;
  io::BagTopics topics;
};

int RunConvert(const ConvertArgs& args) {
  std::string error;
  if (!args.topics.IsValid(&error)) return Fail(error);
  const bool in_bag = io::IsBagPath(args.input), out_bag = io::IsBagPath(args.output);
  if (in_bag == out_bag)
    return Fail(in_bag ? "both IN and OUT are bags; one must be a log directory"
                       : "neither IN nor OUT ends in .bag; one must be a bag");
  io::ConvertSummary summary;
  if (out_bag) {
    std::error_code ec;
    if (!std::filesystem::is_directory(args.input, ec))
      return Fail(args.input + ": no such log directory");
    io::LogInfo info;
    info.directory = args.input;
    if (!io::WriteBag(info, args.output, args.topics, &summary, &error))
      return Fail(error, ExitCodeFor(error, args.output));
  } else {
    std::unique_ptr<io::LogSource> source = io::OpenLog(args.input, args.topics, &error);
    if (!source) return Fail(error);
    if (!io::WriteLogDirectory(source.get(), args.output, &summary, &error))
      return Fail(error, kExitFailed);
  }
  std::cout << "converted " << args.input << " -> " << args.output << "\n"
            << summary.BriefReport();
  if (summary.total_written() == 0)
    return Fail(args.input + ": no valid record", kExitBadInput);
  return 0;
}

}  // namespace

Verb AddConvertVerb(CLI::App& app) {
  auto args = std::make_shared<ConvertArgs>();
  auto* cmd = app.add_subcommand(
      "convert",
      "Convert a log directory to a ROS 1 bag or back (by the .bag extension)");
  cmd->add_option("IN", args->input, "Log directory or .bag file")->required();
  cmd->add_option("OUT", args->output, "Bag file or log directory to write")->required();
  AddTopicOptions(cmd, &args->topics);
  return {cmd, [args] { return RunConvert(*args); }};
}

}  // namespace feeler::cli
