// `feeler excite chirp|aprbs -o motor_cmd.csv`: a bench excitation as the
// motor command file the bench replays (LOG_FORMAT.md), the same signals the
// simulator's bench scenarios use (ident/excitation.h).
#include <cmath>
#include <optional>

#include "feeler/ident/excitation.h"
#include "verb.h"

namespace feeler::cli {
namespace {

struct ExciteArgs {
  std::string output;
  double rate_hz = 200.0, rest_s = 2.0;
  int64_t start_stamp_ns = 0;
  ident::ChirpOptions chirp;
  std::string sweep = "log";
  ident::AprbsOptions aprbs;
};

// Rest at `rest_value` for rest_s (the decoder's zero is taken from the first
// frames, rod at rest), then the excitation.
int Write(const ExciteArgs& args, const ident::Excitation& x, double rest_value,
          const std::string& what) {
  if (!(args.rest_s >= 0.0) || !std::isfinite(args.rest_s))
    return Fail("excite: --rest must be >= 0");
  ident::SampledSignal s;
  std::string error;
  const int64_t rest_ns = static_cast<int64_t>(std::llround(args.rest_s * 1e9));
  if (!ident::SampleExcitation(x, args.rate_hz, args.start_stamp_ns + rest_ns, &s,
                               &error))
    return Fail("excite: " + error);
  std::vector<int64_t> stamps;
  std::vector<double> values;
  for (int64_t k = 0;; ++k) {
    const int64_t t = args.start_stamp_ns + std::llround(k * 1e9 / args.rate_hz);
    if (t >= s.stamp_ns.front()) break;
    stamps.push_back(t);
    values.push_back(rest_value);
  }
  stamps.insert(stamps.end(), s.stamp_ns.begin(), s.stamp_ns.end());
  values.insert(values.end(), s.value.begin(), s.value.end());
  if (!ident::WriteMotorCommandCsv(args.output, stamps, values, &error))
    return Fail("excite: " + error, kExitFailed);  // Only the output can fail here.
  std::cout << "wrote " << what << " to " << args.output << ": " << stamps.size()
            << " commands at " << args.rate_hz << " Hz (" << args.rest_s
            << " s at rest, then " << x.duration_s() << " s)\n";
  return 0;
}

int RunChirp(ExciteArgs args) {
  if (args.sweep == "linear")
    args.chirp.sweep = ident::ChirpOptions::Sweep::kLinear;
  else
    args.chirp.sweep = ident::ChirpOptions::Sweep::kLogarithmic;
  std::string error;
  const auto c = ident::Chirp::Create(args.chirp, &error);
  if (!c) return Fail("excite chirp: " + error);
  return Write(args, *c, args.chirp.offset_rad, args.sweep + " chirp");
}

int RunAprbs(const ExciteArgs& args) {
  std::string error;
  const auto a = ident::Aprbs::Create(args.aprbs, &error);
  if (!a) return Fail("excite aprbs: " + error);
  return Write(args, *a, 0.0, "APRBS");
}

void CommonOptions(CLI::App* cmd, ExciteArgs* args) {
  cmd->add_option("-o,--output", args->output, "Output motor_cmd.csv")->required();
  cmd->add_option("--rate", args->rate_hz, "Command rate (Hz)")->capture_default_str();
  cmd->add_option("--rest", args->rest_s,
                  "Seconds at rest before the excitation (for the FT zero)")
      ->capture_default_str();
  cmd->add_option("--start-stamp", args->start_stamp_ns, "First stamp (ns)")
      ->capture_default_str();
  cmd->add_option("--duration", args->chirp.duration_s, "Excitation length (s)")
      ->capture_default_str();
}

}  // namespace

Verb AddExciteVerb(CLI::App& app) {
  auto args = std::make_shared<ExciteArgs>();
  auto* cmd = app.add_subcommand(
      "excite", "Write a bench excitation (chirp or APRBS) as motor_cmd.csv");
  cmd->require_subcommand(1);

  auto* chirp = cmd->add_subcommand("chirp", "Sine sweep θ* = offset + A sin φ(t)");
  CommonOptions(chirp, args.get());
  chirp->add_option("--amplitude", args->chirp.amplitude_rad, "A (rad)")
      ->capture_default_str();
  chirp->add_option("--start-hz", args->chirp.start_hz, "Start frequency (Hz)")
      ->capture_default_str();
  chirp->add_option("--end-hz", args->chirp.end_hz, "End frequency (Hz)")
      ->capture_default_str();
  chirp->add_option("--offset", args->chirp.offset_rad, "Mean angle (rad)")
      ->capture_default_str();
  chirp->add_option("--sweep", args->sweep, "log (equal time per octave) or linear")
      ->check(CLI::IsMember({"log", "linear"}))
      ->capture_default_str();

  auto* aprbs = cmd->add_subcommand(
      "aprbs", "Amplitude-modulated PRBS: random levels held for random times");
  CommonOptions(aprbs, args.get());
  aprbs->add_option("--min-level", args->aprbs.min_level_rad, "Lowest level (rad)")
      ->capture_default_str();
  aprbs->add_option("--max-level", args->aprbs.max_level_rad, "Highest level (rad)")
      ->capture_default_str();
  aprbs->add_option("--min-hold", args->aprbs.min_hold_s, "Shortest hold (s)")
      ->capture_default_str();
  aprbs->add_option("--max-hold", args->aprbs.max_hold_s, "Longest hold (s)")
      ->capture_default_str();
  aprbs->add_option("--seed", args->aprbs.seed, "Random seed")->capture_default_str();

  return {cmd, [args, chirp] {
            if (chirp->parsed()) return RunChirp(*args);
            ExciteArgs a = *args;
            a.aprbs.duration_s = a.chirp.duration_s;  // --duration is shared
            return RunAprbs(a);
          }};
}

}  // namespace feeler::cli
