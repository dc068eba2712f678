#include "feeler/pipeline/campaign.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "campaign_io.h"
#include "feeler/common/check.h"
#include "feeler/common/error.h"
#include "feeler/config/resources.h"

extern char** environ;

namespace feeler::pipeline {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

const std::set<std::string> kVerbs = {"simulate", "reconstruct", "identify", "diagnose"};

// The ids of SYSTEM.md §10 (and `none`, a log without an injected effect).
const std::set<std::string> kEffects = {"none",
                                        "stiffness_scale",
                                        "tip_sphere_radius",
                                        "large_deflection",
                                        "quadratic_drag",
                                        "added_mass",
                                        "higher_modes",
                                        "shaft_contact",
                                        "contact_friction",
                                        "encoder_offset",
                                        "motor_backlash",
                                        "ft_bias_drift",
                                        "time_offset",
                                        "mocap_lever_arm"};

// Strict reading of the spec: every error names file, line and key.
class SpecReader {
 public:
  explicit SpecReader(std::string file) : file_(std::move(file)) {}

  bool Fail(const YAML::Node& node, const std::string& key, const std::string& reason) {
    std::ostringstream s;
    s << file_;
    if (node.IsDefined() && node.Mark().line >= 0) s << ":" << node.Mark().line + 1;
    s << ": " << key << ": " << reason;
    error_ = s.str();
    return false;
  }
  const std::string& error() const { return error_; }

  bool Keys(const YAML::Node& map, const std::string& where,
            const std::set<std::string>& allowed) {
    if (!map.IsMap())
      return Fail(map, where.empty() ? "(top)" : where, "must be a mapping");
    for (const auto& kv : map) {
      const std::string key = kv.first.as<std::string>();
      if (!allowed.count(key)) return Fail(kv.first, Join(where, key), "unknown key");
    }
    return true;
  }

  bool String(const YAML::Node& n, const std::string& key, std::string* out) {
    if (!n.IsScalar()) return Fail(n, key, "must be a string");
    *out = n.as<std::string>();
    return true;
  }
  bool Double(const YAML::Node& n, const std::string& key, double* out) {
    if (!n.IsScalar()) return Fail(n, key, "must be a number");
    try {
      *out = n.as<double>();
    } catch (const YAML::Exception&) {
      return Fail(n, key, "must be a number, got '" + n.as<std::string>() + "'");
    }
    if (!std::isfinite(*out)) return Fail(n, key, "must be finite");
    return true;
  }
  bool Int(const YAML::Node& n, const std::string& key, int* out) {
    if (!n.IsScalar()) return Fail(n, key, "must be an integer");
    try {
      *out = n.as<int>();
    } catch (const YAML::Exception&) {
      return Fail(n, key, "must be an integer, got '" + n.as<std::string>() + "'");
    }
    return true;
  }
  bool Strings(const YAML::Node& n, const std::string& key,
               std::vector<std::string>* out) {
    if (!n.IsSequence()) return Fail(n, key, "must be a list of strings");
    for (const auto& e : n) {
      std::string s;
      if (!String(e, key, &s)) return false;
      out->push_back(s);
    }
    return true;
  }
  // A list of seeds, or {first: S, count: N}.
  bool Seeds(const YAML::Node& n, const std::string& key, std::vector<int>* out) {
    out->clear();
    if (n.IsSequence()) {
      for (const auto& e : n) {
        int s = 0;
        if (!Int(e, key, &s)) return false;
        if (s < 0) return Fail(e, key, "seeds must be >= 0");
        out->push_back(s);
      }
    } else if (n.IsMap()) {
      if (!Keys(n, key, {"first", "count"})) return false;
      int first = 1, count = 0;
      if (n["first"] && !Int(n["first"], key + ".first", &first)) return false;
      if (!n["count"]) return Fail(n, key + ".count", "missing");
      if (!Int(n["count"], key + ".count", &count)) return false;
      if (first < 0 || count < 1) return Fail(n, key, "needs first >= 0 and count >= 1");
      for (int i = 0; i < count; ++i) out->push_back(first + i);
    } else {
      return Fail(n, key, "must be a list or {first, count}");
    }
    if (out->empty()) return Fail(n, key, "no seed");
    return true;
  }

  static std::string Join(const std::string& a, const std::string& b) {
    return a.empty() ? b : a + "." + b;
  }

 private:
  std::string file_;
  std::string error_;
};

bool ValidName(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' ||
          c == '.'))
      return false;
  return true;
}

// `{value}` in a template becomes the draw's value (17 significant digits).
std::string Substitute(const std::string& text, bool has_value, double value) {
  const std::string key = "{value}";
  std::string out = text;
  if (!has_value) return out;
  std::ostringstream v;
  v << std::setprecision(17) << value;
  for (std::size_t p = out.find(key); p != std::string::npos; p = out.find(key, p))
    out.replace(p, key.size(), v.str()), p += v.str().size();
  return out;
}

struct EffectEntry {
  std::string id;
  std::vector<double> values;  ///< Empty: one draw without a value.
  std::vector<std::string> scenarios;
  std::vector<int> seeds;
  std::vector<std::string> simulate, process;
  bool custom_simulate = false;
};

struct ConfigEntry {
  std::string name = "default";
  std::vector<std::string> set, simulate, process;
};

std::string ResolveScenario(const std::string& spec_dir, const std::string& name) {
  const bool is_file = name.size() > 5 && name.substr(name.size() - 5) == ".yaml";
  const std::string file = is_file ? name : name + ".yaml";
  std::error_code ec;
  if (fs::path(file).is_absolute() && fs::exists(file, ec)) return file;
  const fs::path local = fs::path(spec_dir) / file;
  if (fs::exists(local, ec)) return fs::absolute(local, ec).lexically_normal().string();
  const std::string shipped = config::FindDataFile("scenarios/" + file);
  if (!shipped.empty()) return fs::absolute(shipped, ec).lexically_normal().string();
  return "";
}

std::string Stem(const std::string& path) { return fs::path(path).stem().string(); }

}  // namespace

bool LoadCampaignSpec(const std::string& path, CampaignSpec* spec, std::string* error) {
  FEELER_CHECK(spec != nullptr);
  *spec = CampaignSpec();
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    return common::Fail(error, path + ": cannot open");
  } catch (const YAML::Exception& e) {
    return common::Fail(error,
                        path + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  SpecReader r(path);
  auto fail = [&] { return common::Fail(error, r.error()); };
  if (!r.Keys(root, "",
              {"name", "description", "scenarios", "seeds", "duration_s", "effects",
               "configs", "steps", "figures"}))
    return fail();
  std::error_code ec;
  spec->path = fs::absolute(path, ec).lexically_normal().string();
  const std::string dir = fs::path(spec->path).parent_path().string();
  spec->name = Stem(path);
  if (root["name"] && !r.String(root["name"], "name", &spec->name)) return fail();
  if (!ValidName(spec->name))
    return common::Fail(error, path + ": name: letters, digits, '_', '-', '.' only");
  if (root["duration_s"]) {
    if (!r.Double(root["duration_s"], "duration_s", &spec->duration_s)) return fail();
    if (spec->duration_s <= 0)
      return r.Fail(root["duration_s"], "duration_s", "must be > 0"), fail();
  }

  std::vector<std::string> scenarios;
  if (root["scenarios"] && !r.Strings(root["scenarios"], "scenarios", &scenarios))
    return fail();
  std::vector<int> seeds = {1};
  if (root["seeds"] && !r.Seeds(root["seeds"], "seeds", &seeds)) return fail();

  // Steps.
  if (!root["steps"]) return r.Fail(root, "steps", "missing"), fail();
  const YAML::Node steps = root["steps"];
  if (!steps.IsSequence() || steps.size() == 0)
    return r.Fail(steps, "steps", "must be a non-empty list"), fail();
  std::set<std::string> step_names;
  for (const auto& s : steps) {
    CampaignStep step;
    if (s.IsScalar()) {
      step.verb = s.as<std::string>();
    } else {
      if (!r.Keys(s, "steps[]", {"verb", "name", "args"})) return fail();
      if (!s["verb"]) return r.Fail(s, "steps[].verb", "missing"), fail();
      if (!r.String(s["verb"], "steps[].verb", &step.verb)) return fail();
      if (s["name"] && !r.String(s["name"], "steps[].name", &step.name)) return fail();
      if (s["args"] && !r.Strings(s["args"], "steps[].args", &step.args)) return fail();
    }
    if (!kVerbs.count(step.verb))
      return r.Fail(s, "steps[].verb",
                    "'" + step.verb +
                        "' is not one of simulate, reconstruct, identify, diagnose"),
             fail();
    if (step.name.empty()) step.name = step.verb;
    if (!ValidName(step.name) || step.name == "log")
      return r.Fail(s, "steps[].name", "'" + step.name + "' is not a valid step name"),
             fail();
    if (!step_names.insert(step.name).second)
      return r.Fail(s, "steps[].name",
                    "two steps named '" + step.name + "' (give them names)"),
             fail();
    if ((spec->steps.empty()) != (step.verb == "simulate"))
      return r.Fail(s, "steps", "simulate must be the first step, and only the first"),
             fail();
    spec->steps.push_back(step);
  }

  // Figures: name -> "step:path".
  if (root["figures"]) {
    const YAML::Node f = root["figures"];
    if (!f.IsMap())
      return r.Fail(f, "figures", "must map names to 'step:json.path'"), fail();
    for (const auto& kv : f) {
      CampaignFigure fig;
      fig.name = kv.first.as<std::string>();
      std::string text;
      if (!r.String(kv.second, "figures." + fig.name, &text)) return fail();
      const std::size_t colon = text.find(':');
      if (!ValidName(fig.name) || colon == std::string::npos || colon + 1 == text.size())
        return r.Fail(kv.second, "figures." + fig.name, "must be 'step:json.path'"),
               fail();
      fig.step = text.substr(0, colon);
      fig.path = text.substr(colon + 1);
      if (!step_names.count(fig.step) || fig.step == "simulate")
        return r.Fail(kv.second, "figures." + fig.name,
                      "step '" + fig.step + "' is not a step that writes summary.json"),
               fail();
      spec->figures.push_back(fig);
    }
  }

  // Effects.
  std::vector<EffectEntry> effects;
  if (root["effects"]) {
    const YAML::Node list = root["effects"];
    if (!list.IsSequence()) return r.Fail(list, "effects", "must be a list"), fail();
    for (const auto& e : list) {
      EffectEntry entry;
      if (!r.Keys(e, "effects[]",
                  {"id", "values", "range", "count", "scenarios", "seeds", "simulate",
                   "process"}))
        return fail();
      if (!e["id"]) return r.Fail(e, "effects[].id", "missing"), fail();
      if (!r.String(e["id"], "effects[].id", &entry.id)) return fail();
      if (!kEffects.count(entry.id))
        return r.Fail(e["id"], "effects[].id",
                      "'" + entry.id + "' is not an effect of SYSTEM.md §10 (or none)"),
               fail();
      const std::string key = "effects[" + entry.id + "]";
      if (e["values"] && e["range"])
        return r.Fail(e, key, "give values or range, not both"), fail();
      if (e["values"]) {
        if (!e["values"].IsSequence() || e["values"].size() == 0)
          return r.Fail(e["values"], key + ".values", "must be a non-empty list"), fail();
        for (const auto& v : e["values"]) {
          double x = 0;
          if (!r.Double(v, key + ".values", &x)) return fail();
          entry.values.push_back(x);
        }
      }
      if (e["range"]) {
        const YAML::Node range = e["range"];
        double lo = 0, hi = 0;
        int count = 0;
        if (!range.IsSequence() || range.size() != 2)
          return r.Fail(range, key + ".range", "must be [low, high]"), fail();
        if (!r.Double(range[0], key + ".range", &lo) ||
            !r.Double(range[1], key + ".range", &hi))
          return fail();
        if (!e["count"])
          return r.Fail(e, key + ".count", "a range needs a count"), fail();
        if (!r.Int(e["count"], key + ".count", &count)) return fail();
        if (count < 1 || (count > 1 && !(hi > lo)))
          return r.Fail(range, key + ".range", "needs low < high and count >= 1"), fail();
        // Evenly spaced, both ends included: the draws are the same on every
        // machine and cover the range for accuracy-against-parameter plots.
        for (int i = 0; i < count; ++i)
          entry.values.push_back(count == 1 ? lo : lo + (hi - lo) * i / (count - 1));
      } else if (e["count"]) {
        return r.Fail(e["count"], key + ".count", "count goes with range"), fail();
      }
      if (entry.id == "none" && !entry.values.empty())
        return r.Fail(e, key, "the clean entry takes no values"), fail();
      entry.scenarios = scenarios;
      if (e["scenarios"]) {
        entry.scenarios.clear();
        if (!r.Strings(e["scenarios"], key + ".scenarios", &entry.scenarios))
          return fail();
      }
      entry.seeds = seeds;
      if (e["seeds"] && !r.Seeds(e["seeds"], key + ".seeds", &entry.seeds)) return fail();
      if (e["simulate"]) {
        entry.custom_simulate = true;
        if (!r.Strings(e["simulate"], key + ".simulate", &entry.simulate)) return fail();
      }
      if (e["process"] && !r.Strings(e["process"], key + ".process", &entry.process))
        return fail();
      if (entry.scenarios.empty())
        return r.Fail(e, key + ".scenarios", "no scenario"), fail();
      effects.push_back(entry);
    }
  } else {
    EffectEntry clean;
    clean.id = "none";
    clean.scenarios = scenarios;
    clean.seeds = seeds;
    if (scenarios.empty()) return r.Fail(root, "scenarios", "missing"), fail();
    effects.push_back(clean);
  }

  // Configs.
  std::vector<ConfigEntry> configs;
  if (root["configs"]) {
    const YAML::Node list = root["configs"];
    if (!list.IsSequence() || list.size() == 0)
      return r.Fail(list, "configs", "must be a non-empty list"), fail();
    std::set<std::string> names;
    for (const auto& c : list) {
      ConfigEntry entry;
      if (!r.Keys(c, "configs[]", {"name", "set", "simulate", "process"})) return fail();
      if (!c["name"]) return r.Fail(c, "configs[].name", "missing"), fail();
      if (!r.String(c["name"], "configs[].name", &entry.name)) return fail();
      if (!ValidName(entry.name) || !names.insert(entry.name).second)
        return r.Fail(c["name"], "configs[].name",
                      "'" + entry.name + "' invalid or repeated"),
               fail();
      const std::string key = "configs[" + entry.name + "]";
      if (c["set"] && !r.Strings(c["set"], key + ".set", &entry.set)) return fail();
      if (c["simulate"] && !r.Strings(c["simulate"], key + ".simulate", &entry.simulate))
        return fail();
      if (c["process"] && !r.Strings(c["process"], key + ".process", &entry.process))
        return fail();
      configs.push_back(entry);
    }
  } else {
    configs.emplace_back();
  }

  // Expansion: effect entry, draw, scenario, seed, config (this order fixes
  // the run indices and so the shards).
  std::map<std::string, std::string> resolved;
  std::set<std::string> ids;
  for (const EffectEntry& e : effects) {
    for (const std::string& s : e.scenarios) {
      if (resolved.count(s)) continue;
      const std::string file = ResolveScenario(dir, s);
      if (file.empty())
        return common::Fail(error, path + ": scenario '" + s +
                                       "' not found (next to the spec " +
                                       "or in data/scenarios/)");
      resolved[s] = file;
    }
    const int draws = e.values.empty() ? 1 : static_cast<int>(e.values.size());
    for (int d = 0; d < draws; ++d) {
      const bool has_value = !e.values.empty();
      const double value = has_value ? e.values[d] : 0.0;
      std::vector<std::string> sim_sets;
      // A clean entry's own sets (a faster stream, ...) apply too.
      if (e.custom_simulate) {
        for (const std::string& t : e.simulate)
          sim_sets.push_back(Substitute(t, has_value, value));
      } else if (e.id != "none") {
        sim_sets.push_back("effects." + e.id + ".enabled=true");
        if (has_value)
          sim_sets.push_back(
              Substitute("effects." + e.id + ".value={value}", true, value));
      }
      for (const std::string& s : e.scenarios) {
        for (int seed : e.seeds) {
          for (const ConfigEntry& c : configs) {
            CampaignRun run;
            run.index = static_cast<int>(spec->runs.size());
            run.scenario = Stem(resolved[s]);
            run.scenario_path = resolved[s];
            // Each draw gets its own noise: seed + 1000 · draw.
            run.seed = seed + 1000 * d;
            run.effect = e.id;
            run.draw = d;
            run.has_value = has_value;
            run.value = value;
            run.config = c.name;
            run.simulate_sets = sim_sets;
            for (const std::string& k : c.set) run.simulate_sets.push_back("config." + k);
            for (const std::string& k : c.simulate) run.simulate_sets.push_back(k);
            for (const std::string& t : e.process)
              run.process_sets.push_back(Substitute(t, has_value, value));
            for (const std::string& k : c.set) run.process_sets.push_back(k);
            for (const std::string& k : c.process) run.process_sets.push_back(k);
            std::ostringstream id;
            id << std::setw(5) << std::setfill('0') << run.index << "-" << run.scenario
               << "-" << run.effect;
            if (has_value) id << "." << std::setw(2) << std::setfill('0') << d;
            id << "-s" << run.seed << "-" << c.name;
            run.id = id.str();
            for (char& ch : run.id)
              if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' ||
                    ch == '-' || ch == '.'))
                ch = '_';
            FEELER_CHECK(ids.insert(run.id).second);  // the index makes it unique
            spec->runs.push_back(std::move(run));
          }
        }
      }
    }
  }
  if (spec->runs.empty())
    return common::Fail(error, path + ": the spec expands to no run");
  return true;
}

bool CampaignShard::Parse(const std::string& text, CampaignShard* shard,
                          std::string* error) {
  const std::size_t slash = text.find('/');
  int i = -1, n = 0;
  try {
    std::size_t a = 0, b = 0;
    if (slash == std::string::npos) throw std::invalid_argument("no slash");
    i = std::stoi(text.substr(0, slash), &a);
    n = std::stoi(text.substr(slash + 1), &b);
    if (a != slash || b != text.size() - slash - 1) throw std::invalid_argument("junk");
  } catch (const std::exception&) {
    return common::Fail(error,
                        "--shard: expected i/n (for example 0/4), got '" + text + "'");
  }
  if (n < 1 || i < 0 || i >= n)
    return common::Fail(error, "--shard " + text + ": needs 0 <= i < n");
  shard->index = i;
  shard->count = n;
  return true;
}

std::string CampaignRunSummary::BriefReport() const {
  std::ostringstream s;
  s << "runs: " << planned << " in the campaign, " << in_shard << " in this shard, "
    << skipped << " already done, " << ok << " ok, " << failed << " failed ("
    << std::fixed << std::setprecision(1) << seconds << " s)\n";
  return s.str();
}

namespace {

Json RunToJson(const CampaignRun& run) {
  Json j;
  j["id"] = run.id;
  j["index"] = run.index;
  j["scenario"] = run.scenario;
  j["seed"] = run.seed;
  j["effect"] = run.effect;
  j["draw"] = run.draw;
  j["value"] = run.has_value ? Json(run.value) : Json();
  j["config"] = run.config;
  return j;
}

// The last non-empty line of a step's output, preferring the verb's own
// "feeler: ..." error line.
std::string LastErrorLine(const std::string& log_path) {
  std::ifstream in(log_path);
  std::string line, last, last_feeler;
  while (std::getline(in, line)) {
    // Progress bars redraw with '\r'; keep what follows the last one.
    const std::size_t cr = line.find_last_of('\r');
    if (cr != std::string::npos) line = line.substr(cr + 1);
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    // CLI11's hint after a usage error says nothing about the error.
    if (line.rfind("Run with --help", 0) == 0) continue;
    last = line;
    if (line.rfind("feeler:", 0) == 0) last_feeler = line;
  }
  return last_feeler.empty() ? last : last_feeler;
}

// Runs argv with stdout and stderr into log_path; the exit code, or 128 +
// signal, or -1 if it could not start (*error says why).
int Spawn(const std::vector<std::string>& argv, const std::string& log_path,
          std::string* error) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    *error = "cannot start " + argv[0] + ": " + std::strerror(rc);
    return -1;
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) {
      *error = std::string("waitpid: ") + std::strerror(errno);
      return -1;
    }
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) {
    *error = "killed by signal " + std::to_string(WTERMSIG(status));
    return 128 + WTERMSIG(status);
  }
  return -1;
}

// The value at a dotted path ("a.b.0.c") in j; null if absent.
Json AtPath(const Json& j, const std::string& path) {
  const Json* at = &j;
  std::stringstream s(path);
  std::string token;
  while (std::getline(s, token, '.')) {
    if (at->is_object()) {
      auto it = at->find(token);
      if (it == at->end()) return Json();
      at = &*it;
    } else if (at->is_array()) {
      char* end = nullptr;
      const long k = std::strtol(token.c_str(), &end, 10);
      if (token.empty() || *end != '\0' || k < 0 || k >= static_cast<long>(at->size()))
        return Json();
      at = &(*at)[k];
    } else {
      return Json();
    }
  }
  return *at;
}

bool ReadJsonFile(const std::string& path, Json* j) {
  std::ifstream in(path);
  if (!in) return false;
  try {
    *j = Json::parse(in);
  } catch (const Json::exception&) {
    return false;
  }
  return true;
}

// One run: its steps in order, stopping at the first failure.
Json ExecuteRun(const CampaignSpec& spec, const CampaignRun& run,
                const CampaignRunOptions& options, bool* ok) {
  const auto start = std::chrono::steady_clock::now();
  const fs::path work = fs::path(options.output_dir) / "work" / run.id;
  std::error_code ec;
  fs::remove_all(work, ec);
  fs::create_directories(work, ec);
  Json record = RunToJson(run);
  record["status"] = "ok";
  record["rc"] = 0;
  record["error"] = Json();
  record["failed_step"] = Json();
  Json& steps = record["steps"];
  steps = Json::array();
  const std::string log_dir = (work / "log").string();
  *ok = true;
  std::map<std::string, Json> summaries;
  for (const CampaignStep& step : spec.steps) {
    std::vector<std::string> argv = {options.feeler_executable, step.verb};
    std::string out_dir;
    if (step.verb == "simulate") {
      argv.insert(argv.end(),
                  {run.scenario_path, "-o", log_dir, "--seed", std::to_string(run.seed)});
      if (spec.duration_s > 0) {
        std::ostringstream d;
        d << std::setprecision(17) << spec.duration_s;
        argv.insert(argv.end(), {"--duration", d.str()});
      }
      for (const std::string& s : run.simulate_sets)
        argv.insert(argv.end(), {"--set", s});
    } else {
      out_dir = (work / step.name).string();
      argv.insert(argv.end(), {log_dir, "-o", out_dir});
      if (step.verb == "reconstruct" || step.verb == "diagnose")
        for (const std::string& s : run.process_sets)
          argv.insert(argv.end(), {"--set", s});
    }
    argv.insert(argv.end(), step.args.begin(), step.args.end());
    const std::string step_log = (work / (step.name + ".log")).string();
    const auto t0 = std::chrono::steady_clock::now();
    std::string spawn_error;
    const int rc = Spawn(argv, step_log, &spawn_error);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    Json s;
    s["name"] = step.name;
    s["verb"] = step.verb;
    s["argv"] = Json(std::vector<std::string>(argv.begin() + 1, argv.end()));
    s["rc"] = rc;
    s["seconds"] = seconds;
    steps.push_back(s);
    if (rc != 0) {
      *ok = false;
      record["status"] = "failed";
      record["rc"] = rc;
      record["failed_step"] = step.name;
      std::string message = spawn_error.empty() ? LastErrorLine(step_log) : spawn_error;
      if (message.empty()) message = "exit " + std::to_string(rc) + " without a message";
      record["error"] = step.name + ": " + message;
      record["log"] = step_log;
      break;
    }
    if (!out_dir.empty()) {
      Json summary;
      if (ReadJsonFile(out_dir + "/summary.json", &summary))
        summaries[step.name] = summary;
    }
  }
  // Figures, from whatever steps ran.
  Json& figures = record["figures"];
  figures = Json::object();
  Json missing = Json::array();
  for (const CampaignFigure& f : spec.figures) {
    auto it = summaries.find(f.step);
    figures[f.name] = it == summaries.end() ? Json() : AtPath(it->second, f.path);
    if (figures[f.name].is_null() && *ok) missing.push_back(f.name);
  }
  if (!missing.empty()) record["missing_figures"] = missing;
  // The diagnosis as the merge reads it: the first diagnose step's ranking.
  for (const CampaignStep& step : spec.steps) {
    if (step.verb != "diagnose" || !summaries.count(step.name)) continue;
    const Json& d = summaries[step.name];
    Json diag;
    diag["significant_gap"] = AtPath(d, "significant_gap");
    Json ranking = Json::array();
    const Json r = AtPath(d, "ranking");
    if (r.is_array())
      for (std::size_t i = 0; i < r.size() && i < 5; ++i) ranking.push_back(r[i]);
    diag["ranking"] = ranking;
    record["diagnosis"] = diag;
    break;
  }
  record["seconds"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (*ok && !options.keep_work) fs::remove_all(work, ec);
  return record;
}

}  // namespace

bool RunCampaign(const CampaignSpec& spec, const CampaignRunOptions& options,
                 CampaignRunSummary* summary) {
  FEELER_CHECK(summary != nullptr);
  FEELER_CHECK(options.jobs >= 1);
  FEELER_CHECK(options.shard.count >= 1 && options.shard.index >= 0 &&
               options.shard.index < options.shard.count);
  *summary = CampaignRunSummary();
  const auto start = std::chrono::steady_clock::now();
  summary->planned = static_cast<int>(spec.runs.size());
  std::error_code ec;
  const fs::path dir(options.output_dir);
  fs::create_directories(dir / "runs", ec);
  if (ec)
    return common::Fail(&summary->error,
                        (dir / "runs").string() + ": cannot create: " + ec.message());
  if (access(options.feeler_executable.c_str(), X_OK) != 0)
    return common::Fail(&summary->error,
                        options.feeler_executable + ": not an executable feeler");

  // The plan: the same for every shard, so concurrent shards may all write it.
  Json plan;
  plan["campaign"] = spec.name;
  plan["spec"] = spec.path;
  plan["steps"] = Json::array();
  for (const CampaignStep& s : spec.steps) plan["steps"].push_back(s.name);
  plan["figures"] = Json::array();
  for (const CampaignFigure& f : spec.figures)
    plan["figures"].push_back({{"name", f.name}, {"step", f.step}, {"path", f.path}});
  plan["runs"] = Json::array();
  for (const CampaignRun& run : spec.runs) plan["runs"].push_back(RunToJson(run));
  Json existing;
  if (ReadJsonFile((dir / "plan.json").string(), &existing) && existing != plan)
    return common::Fail(&summary->error,
                        (dir / "plan.json").string() +
                            ": holds another campaign's plan (a changed spec); use a new "
                            "output directory");
  std::string error;
  if (!WriteFileAtomically((dir / "plan.json").string(), plan.dump(2) + "\n", &error))
    return common::Fail(&summary->error, error);
  {
    std::ifstream in(spec.path, std::ios::binary);
    std::ostringstream copy;
    copy << in.rdbuf();
    if (!WriteFileAtomically((dir / "spec.yaml").string(), copy.str(), &error))
      return common::Fail(&summary->error, error);
  }

  std::vector<const CampaignRun*> todo;
  for (const CampaignRun& run : spec.runs) {
    if (!options.shard.Contains(run.index)) continue;
    ++summary->in_shard;
    const fs::path result = dir / "runs" / (run.id + ".json");
    Json old;
    if (ReadJsonFile(result.string(), &old) &&
        !(options.retry_failed && old.value("status", "") != "ok")) {
      ++summary->skipped;
      continue;
    }
    todo.push_back(&run);
  }

  std::atomic<std::size_t> next{0};
  std::mutex mutex;
  int done = 0;
  auto worker = [&] {
    for (std::size_t k = next++; k < todo.size(); k = next++) {
      const CampaignRun& run = *todo[k];
      bool ok = false;
      const Json record = ExecuteRun(spec, run, options, &ok);
      std::string write_error;
      const bool written =
          WriteFileAtomically((dir / "runs" / (run.id + ".json")).string(),
                              record.dump(2) + "\n", &write_error);
      std::lock_guard<std::mutex> lock(mutex);
      ok = ok && written;
      ++(ok ? summary->ok : summary->failed);
      ++done;
      if (options.progress)
        options.progress(done, static_cast<int>(todo.size()), run, ok,
                         record.value("seconds", 0.0));
    }
  };
  const int threads = std::min<int>(options.jobs, static_cast<int>(todo.size()));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  summary->seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return true;
}

namespace {

// A word for a bash script, single-quoted.
std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

}  // namespace

bool WriteCampaignSlurm(const CampaignSpec& spec, const CampaignSlurmOptions& options,
                        std::string* error) {
  FEELER_CHECK(options.jobs_per_task >= 1);
  const int runs = static_cast<int>(spec.runs.size());
  const int n = options.shards > 0 ? std::min(options.shards, runs) : std::min(runs, 64);
  std::error_code ec;
  const fs::path dir = fs::absolute(options.output_dir, ec);
  fs::create_directories(dir / "slurm", ec);
  if (ec)
    return common::Fail(error,
                        (dir / "slurm").string() + ": cannot create: " + ec.message());
  const std::string exe = Quote(options.feeler_executable);
  const std::string out = Quote(dir.string());
  std::ostringstream a;
  a << "#!/bin/bash\n"
    << "# Campaign " << spec.name << ": " << runs << " runs in " << n
    << " shards; array task i runs the runs k with k mod " << n << " = i.\n"
    << "#SBATCH --job-name=" << spec.name << "\n"
    << "#SBATCH --array=0-" << n - 1;
  if (options.max_parallel > 0) a << "%" << options.max_parallel;
  a << "\n"
    << "#SBATCH --cpus-per-task=" << options.jobs_per_task << "\n"
    << "#SBATCH --time=" << options.time_limit << "\n"
    << "#SBATCH --output=" << (dir / "slurm" / "shard_%a.out").string() << "\n";
  if (!options.partition.empty())
    a << "#SBATCH --partition=" << options.partition << "\n";
  a << "set -euo pipefail\n"
    << ": \"${SLURM_ARRAY_TASK_ID:?not inside a Slurm array task}\"\n"
    << "exec " << exe << " campaign run " << Quote(spec.path) << " -o " << out
    << " --shard \"$SLURM_ARRAY_TASK_ID/" << n << "\" --jobs " << options.jobs_per_task
    << "\n";
  std::ostringstream m;
  m << "#!/bin/bash\n"
    << "# Merges campaign " << spec.name
    << " after its array (afterany: failed tasks too).\n"
    << "#SBATCH --job-name=" << spec.name << "-merge\n"
    << "#SBATCH --cpus-per-task=1\n"
    << "#SBATCH --time=00:30:00\n"
    << "#SBATCH --output=" << (dir / "slurm" / "merge.out").string() << "\n";
  if (!options.partition.empty())
    m << "#SBATCH --partition=" << options.partition << "\n";
  m << "set -euo pipefail\n"
    << "exec " << exe << " campaign merge " << out << "\n";
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# Submits the array, then the merge once every array task has ended.\n"
    << "# Prints the two job ids.\n"
    << "set -euo pipefail\n"
    << "array=$(sbatch --parsable " << Quote((dir / "campaign.sbatch").string()) << ")\n"
    << "array=${array%%;*}\n"
    << "merge=$(sbatch --parsable --dependency=afterany:\"$array\" "
    << Quote((dir / "merge.sbatch").string()) << ")\n"
    << "echo \"$array ${merge%%;*}\"\n";
  const std::pair<std::string, std::string> files[] = {
      {"campaign.sbatch", a.str()}, {"merge.sbatch", m.str()}, {"submit.sh", s.str()}};
  for (const auto& [name, text] : files) {
    const std::string path = (dir / name).string();
    if (!WriteFileAtomically(path, text, error)) return false;
    fs::permissions(
        path, fs::perms::owner_exec | fs::perms::group_exec | fs::perms::others_exec,
        fs::perm_options::add, ec);
  }
  return true;
}

}  // namespace feeler::pipeline
