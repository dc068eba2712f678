#include "feeler/pipeline/identify_log.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "feeler/common/stamp.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::pipeline {
namespace fs = std::filesystem;
namespace {

std::string Num(double x, int digits = 4) {
  if (!std::isfinite(x)) return "n/a";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*g", digits, x);
  return buf;
}

std::string Complex(const std::complex<double>& z) {
  if (std::abs(z.imag()) < 1e-12 * std::max(1.0, std::abs(z))) return Num(z.real());
  return Num(z.real()) + (z.imag() < 0 ? " − " : " + ") + Num(std::abs(z.imag())) + "j";
}

std::string ComplexList(const std::vector<std::complex<double>>& v) {
  if (v.empty()) return "none";
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + Complex(v[i]);
  return s;
}

void AppendRejections(const io::RejectionLog& log, const std::string& indent,
                      std::ostringstream& s) {
  for (const auto& [reason, n] : log.by_reason())
    s << indent << "rejected " << reason << ": " << n << "\n";
  for (const auto& e : log.examples()) s << indent << e << "\n";
}

}  // namespace

bool ReadBenchStreams(const io::LogInfo& info, const config::SystemConfig& config,
                      ident::BenchStreams* streams, DecodeLogSummary* decode,
                      MotorCmdSummary* commands, std::string* error,
                      const std::function<void(double)>& progress) {
  *streams = ident::BenchStreams();
  *commands = MotorCmdSummary();
  DecodeLogOptions d;
  d.log_dir = info.directory;
  d.config = config;
  d.progress = progress;
  // Frames are stamped `latency_s` after they were sampled; the commands when
  // they were sent. Back-dated so that θ* meets the θ it produced.
  const int64_t latency_ns =
      static_cast<int64_t>(std::llround(1e9 * config.sensors.ft.latency_s));
  d.sink = [streams, latency_ns](const sensors::HapticSample& s) {
    streams->stamp_ns.push_back(common::StampSubSaturated(s.stamp_ns, latency_ns));
    streams->gamma_Nm.push_back(s.gamma());
    streams->theta_rad.push_back(s.theta1);
  };
  if (!DecodeLog(d, decode)) {
    *error = decode->error;
    return false;
  }

  const sensors::HapticDecoder::Options enc =
      sensors::HapticDecoder::Options::FromConfig(config);
  io::MotorCmdStream cmd;
  if (!cmd.Open(info, error)) return false;
  io::MotorCmdRow row;
  const double rad_per_tick = 2.0 * M_PI / enc.ticks_per_rev;
  while (cmd.Next(&row, &commands->rejections)) {
    streams->cmd_stamp_ns.push_back(row.stamp_ns);
    streams->theta_ref_rad.push_back((row.ticks1 - enc.zero_ticks) * rad_per_tick);
    ++commands->commands;
  }
  if (commands->commands == 0) {
    *error = info.path(io::MotorCmdStream::FileName()) + ": no valid motor command";
    return false;
  }
  return true;
}

std::string IdentifyLogSummary::BriefReport() const {
  std::ostringstream s;
  s << "haptic: " << decode.BriefReport();
  s << "motor_cmd: " << commands.commands << " commands, rejected "
    << commands.rejections.total() << "\n";
  AppendRejections(commands.rejections, "  ", s);
  for (const auto& w : warnings) s << "warning: " << w << "\n";
  if (error.empty()) s << result.BriefReport();
  return s.str();
}

bool IdentifyLog(const IdentifyLogOptions& options, IdentifyLogSummary* summary) {
  *summary = IdentifyLogSummary();
  summary->options = options.identify;
  summary->latency_s = options.config.sensors.ft.latency_s;
  std::error_code ec;
  if (!fs::is_directory(options.log_dir, ec)) {
    summary->error = options.log_dir + ": no such log directory";
    return false;
  }
  io::LogInfo& info = summary->info;
  std::string e;
  if (!io::ReadLogInfo(options.log_dir, &info, &e)) {
    if (e.find("log.yaml: missing") == std::string::npos) {
      summary->error = e;
      return false;
    }
    info = io::LogInfo();
    info.directory = options.log_dir;
    summary->warnings.push_back(e + "; assuming a bench log");
  }
  if (info.setup != "bench")
    summary->warnings.push_back(
        "log.yaml says setup: " + info.setup +
        "; bench identification assumes a fixed base (a moving ROV adds base motion "
        "to Γ)");

  ident::BenchStreams streams;
  if (!ReadBenchStreams(info, options.config, &streams, &summary->decode,
                        &summary->commands, &summary->error, options.progress))
    return false;
  if (summary->decode.rejected > 0)
    summary->warnings.push_back(std::to_string(summary->decode.rejected) +
                                " haptic rows rejected: short holes are interpolated "
                                "over, long ones are gaps (see below)");
  if (summary->commands.rejections.total() > 0)
    summary->warnings.push_back(std::to_string(summary->commands.rejections.total()) +
                                " motor_cmd rows rejected: the previous command is held "
                                "over them");

  if (!ident::Identify(streams, options.identify, &summary->result, &summary->error)) {
    summary->error = info.directory + ": " + summary->error;
    return false;
  }
  summary->result.log_dir = options.log_dir;
  if (!ident::WriteIdentification(summary->result, options.output_dir, &summary->error))
    return false;
  const std::string report_path = (fs::path(options.output_dir) / "report.md").string();
  std::ofstream f(report_path);
  f << IdentificationReport(*summary);
  f.close();
  if (!f) {
    summary->error = report_path + ": cannot write the report";
    return false;
  }
  return true;
}

std::string IdentificationReport(const IdentifyLogSummary& sum) {
  const ident::IdentifyResult& r = sum.result;
  std::ostringstream s;
  s << "# Bench identification of `" << sum.info.directory << "`\n\n";
  s << "Log: setup `" << sum.info.setup << "`, medium `" << sum.info.medium << "`";
  if (!sum.info.description.empty()) s << ", " << sum.info.description;
  s << ".\n\n## Input\n\n";
  s << "- `haptic.csv`: " << sum.decode.frames_read << " frames read, "
    << sum.decode.decoded << " decoded, " << sum.decode.rejected << " rejected";
  if (sum.decode.resets) s << ", " << sum.decode.resets << " reset flags";
  s << "\n- `motor_cmd.csv`: " << sum.commands.commands << " commands, "
    << sum.commands.rejections.total() << " rejected\n";
  std::ostringstream rej;
  AppendRejections(sum.decode.rejections, "  - ", rej);
  AppendRejections(sum.commands.rejections, "  - ", rej);
  s << rej.str();
  s << "\n## Signals and band\n\n"
    << "Γ is the zeroed z-moment in A, θ the motor-1 encoder angle of each haptic "
       "frame, stamped at its sampling instant (the frame stamp minus "
       "sensors.ft.latency_s = "
    << Num(1e3 * sum.latency_s)
    << " ms), θ* the motor-1 command, held (zero-order hold) at those instants. The "
       "three are then interpolated linearly onto a uniform grid at the "
       "mean frame rate of the longest gap-free segment (a gap is an interval "
       "longer than "
    << Num(sum.options.resample.gap_factor)
    << "× the median), so that input and output see the same interpolation.\n\n"
    << "- grid: " << r.grid.size() << " samples at " << Num(r.grid.rate_hz) << " Hz ("
    << Num(r.duration_s) << " s); frame interval median "
    << Num(1e3 * r.grid.median_interval_s) << " ms, std "
    << Num(1e3 * r.grid.interval_std_s) << " ms\n"
    << "- gaps: " << r.grid.gaps.size() << "\n"
    << (r.motor.output_error
            ? ""
            : "- trustworthy band (" + Num(sum.options.resample.trustworthy_fraction) +
                  " × rate): 0–" + Num(r.trustworthy_max_rad_s) + " rad/s\n")
    << "- band with excitation: " << Num(r.band_min_rad_s) << "–" << Num(r.band_max_rad_s)
    << " rad/s\n"
    << "- Welch: segments of " << r.welch_segment_length
    << " samples, 50 % overlap, Hann; resolution "
    << Num(2.0 * M_PI * r.grid.rate_hz / std::max<size_t>(1, r.welch_segment_length))
    << " rad/s\n\n";

  if (r.motor.output_error) {
    s << "## Output-error fit on the stamps\n\n"
      << "The grid and the Welch responses above are for display (and the "
         "damping-independent rod fit). The models below are fitted to the "
         "samples at their own instants: θ* held from each command as the servo "
         "holds it (the command delay estimated with the motor model), the "
         "model simulated exactly between the stamps, nothing interpolated. "
         "The rod is fitted from θ* through the identified servo. Held-out "
         "data: every "
      << Num(1.0 / std::max(1e-9, sum.options.oe.validation_fraction)) << "th block of "
      << Num(sum.options.oe.block_s) << " s (validation fit below).\n\n"
      << "Trustworthy band: where the relative standard error of the fitted "
         "response (from the fit's covariance, σ²(JᵀJ)⁻¹) is at most "
      << Num(100 * sum.options.max_relative_std)
      << " % and the data's correction to the model (the residual's Fourier "
         "integral on the stamps against the held command's, `stamps` rows of "
         "frf.csv) is at most "
      << Num(100 * sum.options.max_unmodelled)
      << " % of the response, both at ±5 % frequency resolution, within the "
         "excited band and below Nyquist ("
      << Num(r.nyquist_rad_s)
      << " rad/s). Inside the band, the stretches that miss a bound are listed "
         "(anti-resonances, where |H| is small; the top of a lightly damped "
         "peak; too little signal):\n\n";
    for (const ident::SystemIdentification* sys : {&r.motor, &r.rod}) {
      if (!sys->output_error) continue;
      s << "- " << sys->name << ": " << Num(sys->band_min_rad_s) << "–"
        << Num(sys->band_max_rad_s) << " rad/s";
      for (const auto& h : sys->band_holes)
        s << ", except " << Num(h.first) << "–" << Num(h.second) << " rad/s";
      s << "; fit " << Num(sys->oe.fit_train_percent) << " % (training), "
        << Num(sys->oe.fit_validation_percent) << " % (validation), residual RMS "
        << Num(sys->oe.noise_std);
      if (sys == &r.motor) s << "; command delay " << Num(1e3 * sys->oe.delay_s) << " ms";
      s << "\n";
    }
    if (!r.rod.candidates.empty()) {
      s << "\nRod model order (lowest validation BIC among the admissible; "
           "inadmissible: two modes within one resonance, or a mode outside "
           "the excited range or above Nyquist):\n\n| modes | ω_n (rad/s) | validation "
           "fit % | BIC | "
           "admissible |\n| --- | --- | --- | --- | --- |\n";
      for (const auto& c : r.rod.candidates) {
        std::string wn;
        for (size_t i = 0; i < c.modes.size(); ++i)
          wn += (i ? ", " : "") + Num(c.modes[i].natural_frequency_rad_s);
        s << "| " << c.structure.denominator_order / 2 << " | " << wn << " | "
          << Num(c.fit_validation_percent) << " | " << Num(c.bic_validation, 7) << " | "
          << (c.admissible ? "yes" : "no")
          << (c.structure.denominator_order == r.rod.oe.structure.denominator_order
                  ? " (chosen)"
                  : "")
          << " |\n";
      }
    }
    s << "\n";
  }
  s << (r.motor.output_error
            ? "## Transfer functions (output error; fit % on validation)\n\n"
            : "## Transfer functions (fitted to Welch H1)\n\n")
    << "| system | orders (num/den) | ω_n (rad/s) | ζ | fit % | poles | zeros |\n"
    << "| --- | --- | --- | --- | --- | --- | --- |\n";
  for (const ident::SystemIdentification* sys : {&r.motor, &r.rod}) {
    if (!sys->identified) {
      s << "| " << sys->name << " (" << sys->input << " → " << sys->output
        << ") | not identified | | | | | |\n";
      continue;
    }
    const auto& f = sys->fit;
    std::string wn, z;
    for (size_t i = 0; i < f.modes.size(); ++i) {
      wn += (i ? ", " : "") + Num(f.modes[i].natural_frequency_rad_s);
      z += (i ? ", " : "") + Num(f.modes[i].damping_ratio);
    }
    s << "| " << sys->name << " (" << sys->input << " → " << sys->output << ") | "
      << f.model.numerator_order() << "/" << f.model.denominator_order() << " | "
      << (wn.empty() ? "none" : wn) << " | " << (z.empty() ? "none" : z) << " | "
      << Num(f.fit_percent) << " | " << ComplexList(f.poles) << " | "
      << ComplexList(f.zeros) << " |\n";
  }
  if (r.rod_structural_ok) {
    const auto& rs = r.rod_structural;
    double zmin = 0.0, zmax = 0.0;
    if (!rs.damping.empty()) {
      zmin = *std::min_element(rs.damping.begin(), rs.damping.end());
      zmax = *std::max_element(rs.damping.begin(), rs.damping.end());
    }
    s << "\nRod, damping-independent (Re(H/(c+H)) = ω²/ω_n², see ident/rod_fit.h): "
         "ω_n "
      << Num(rs.omega_n_rad_s) << " rad/s, c " << Num(rs.stiffness_Nm_rad)
      << " N·m/rad from " << rs.num_points << " points (RMS relative residual "
      << Num(rs.rms_residual) << "); equivalent damping ratio " << Num(zmin) << "–"
      << Num(zmax)
      << " across them. For a single-mode rod whose damping depends on the "
         "amplitude (drag in water) this ω_n holds where the linear fit's does "
         "not; a wide spread of the equivalent damping says so.\n";
  }
  const auto& a = r.arx;
  s << "\n## ARX model of the motor (θ* → θ)\n\n"
    << "ARX(" << a.model.a.size() << ", " << a.model.b.size() << ", " << a.model.nk
    << ") at Ts = " << Num(1e3 * a.model.sample_time_s) << " ms: fit "
    << Num(a.fit_train_percent) << " % on the first " << a.num_train
    << " samples (training), " << Num(a.fit_validation_percent) << " % on the last "
    << a.num_validation
    << " (validation), by simulation from θ* (NRMSE, SYSTEM.md §5). Continuous "
       "poles: "
    << ComplexList(a.continuous_poles);
  for (const auto& m : a.continuous_modes)
    s << "; ω_n " << Num(m.natural_frequency_rad_s) << " rad/s, ζ "
      << Num(m.damping_ratio);
  s << ".\n\n## Bode plots\n\n"
    << "![Bode plots: FFT ratio, Welch H1 with coherence, fitted model](bode.png)\n\n"
    << "(`scripts/plot_bode.py OUTDIR` draws `bode.png` from `frf.csv` and "
       "`tf.yaml`.)\n";
  if (!sum.warnings.empty() || !r.warnings.empty()) {
    s << "\n## Warnings\n\n";
    for (const auto& w : sum.warnings) s << "- " << w << "\n";
    for (const auto& w : r.warnings) s << "- " << w << "\n";
  }
  return s.str();
}

}  // namespace feeler::pipeline
