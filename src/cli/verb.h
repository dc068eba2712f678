// The command-line verbs of `feeler`. Each verb lives in its own file and
// registers a subcommand; the verb's `run` is called when it was parsed. The
// verbs are thin: they parse options, call the library and print a summary.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <iostream>
#include <memory>
#include <string>

#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"

namespace feeler::cli {

// Exit codes, the same for every verb: 0 success (damaged input read in part
// included: the damage is counted), 1 the job ran but failed (an output that
// cannot be written, a full disk, an internal error), 2 bad usage or input
// (an unknown option or out-of-range value, a missing or unreadable file, an
// invalid config, scenario or log).
constexpr int kExitFailed = 1;
constexpr int kExitBadInput = 2;

inline int Fail(const std::string& message, int code = kExitBadInput) {
  std::cerr << "feeler: " << message << "\n";
  return code;
}

/// The exit code of a failed job: kExitFailed when `error` is about the
/// output (it names a path under `output`), else kExitBadInput.
inline int ExitCodeFor(const std::string& error, const std::string& output) {
  return !output.empty() && error.compare(0, output.size(), output) == 0 ? kExitFailed
                                                                         : kExitBadInput;
}

/// The log.yaml of a log directory, or of a bag (beside it, io::OpenLog).
/// A directory without log.yaml gets the defaults, with a warning on stderr.
/// False with a one-line error otherwise.
bool ReadLogInfoForVerb(const std::string& log, io::LogInfo* info, std::string* error);

/// --topic-haptic, --topic-motor, --topic-mocap, --topic-imu, --topic-depth:
/// the bag topic names (defaults of LOG_FORMAT.md).
void AddTopicOptions(CLI::App* command, io::BagTopics* topics);

struct Verb {
  CLI::App* command = nullptr;
  std::function<int()> run;
};

// Each Add*Verb adds its subcommand to `app`; the options it binds live in
// state owned by the returned `run`.
Verb AddConvertVerb(CLI::App& app);
Verb AddDecodeVerb(CLI::App& app);
Verb AddSimulateVerb(CLI::App& app);
Verb AddReconstructVerb(CLI::App& app);
Verb AddIdentifyVerb(CLI::App& app);
Verb AddExciteVerb(CLI::App& app);
Verb AddCampaignVerb(CLI::App& app);
Verb AddDiagnoseVerb(CLI::App& app);

}  // namespace feeler::cli
