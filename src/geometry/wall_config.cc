#include "feeler/geometry/wall_config.h"

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "config/yaml_archive.h"

namespace feeler::geometry {
namespace {

constexpr double kTwoPi = 6.28318530717958647692;
const char* const kTypes[] = {"plane",      "polyline", "cylinder", "corner",
                              "corrugated", "step",     "mesh"};

double Cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Proper or touching intersection of segments [p1, p2] and [q1, q2].
bool SegmentsIntersect(const Eigen::Vector2d& p1, const Eigen::Vector2d& p2,
                       const Eigen::Vector2d& q1, const Eigen::Vector2d& q2) {
  const Eigen::Vector2d r = p2 - p1, s = q2 - q1;
  const double denom = Cross2(r, s);
  const Eigen::Vector2d qp = q1 - p1;
  if (std::abs(denom) < 1e-15 * r.norm() * s.norm()) {
    if (std::abs(Cross2(qp, r)) > 1e-12 * r.norm()) return false;  // Parallel apart.
    const double rr = r.squaredNorm();
    const double t0 = qp.dot(r) / rr, t1 = (q2 - p1).dot(r) / rr;
    return std::max(t0, t1) >= 0.0 && std::min(t0, t1) <= 1.0;  // Collinear overlap.
  }
  const double t = Cross2(qp, s) / denom, u = Cross2(qp, r) / denom;
  return t >= 0.0 && t <= 1.0 && u >= 0.0 && u <= 1.0;
}

}  // namespace

std::string CheckNormal(const Eigen::Vector3d& normal) {
  if (!normal.allFinite() || normal.norm() < 1e-9) return "must be a non-zero vector";
  return {};
}

std::string CheckAlong(const Eigen::Vector3d& along, const Eigen::Vector3d& normal) {
  if (!along.allFinite() || along.norm() < 1e-9) return "must be a non-zero vector";
  if (normal.allFinite() && normal.norm() >= 1e-9 &&
      along.normalized().cross(normal.normalized()).norm() < 1e-6)
    return "must not be parallel to the normal";
  return {};
}

std::string CheckPolyline(const Eigen::Matrix<double, Eigen::Dynamic, 2>& v) {
  const int n = static_cast<int>(v.rows());
  if (n < 2) return "needs at least 2 vertices [x, y]";
  for (int i = 0; i + 1 < n; ++i) {
    if ((v.row(i + 1) - v.row(i)).norm() < 1e-9)
      return "vertices " + std::to_string(i) + " and " + std::to_string(i + 1) +
             " coincide";
  }
  for (int i = 1; i + 1 < n; ++i) {
    const Eigen::Vector2d e0 = (v.row(i) - v.row(i - 1)).normalized().transpose();
    const Eigen::Vector2d e1 = (v.row(i + 1) - v.row(i)).normalized().transpose();
    if (e0.dot(e1) < -1.0 + 1e-9)
      return "the path folds back on itself at vertex " + std::to_string(i);
  }
  // The end segments continue as rays: test them as long segments.
  const double far = 1e6;
  std::vector<Eigen::Vector2d> p(n + 2);
  for (int i = 0; i < n; ++i) p[i + 1] = v.row(i).transpose();
  p[0] = p[1] - far * (p[2] - p[1]).normalized();
  p[n + 1] = p[n] + far * (p[n] - p[n - 1]).normalized();
  const int pieces = n + 1;  // Piece k joins p[k] and p[k + 1].
  for (int i = 0; i < pieces; ++i) {
    for (int j = i + 2; j < pieces; ++j) {
      if (SegmentsIntersect(p[i], p[i + 1], p[j], p[j + 1]))
        return "the path (with its end rays) intersects itself";
    }
  }
  return {};
}

std::string CheckCornerHeadings(double h1, double h2) {
  if (!std::isfinite(h1) || !std::isfinite(h2)) return "headings must be finite";
  double opening = std::fmod(h2 - h1, kTwoPi);
  if (opening < 0) opening += kTwoPi;
  if (opening < 1e-3 || opening > kTwoPi - 1e-3)
    return "the two walls must not coincide (opening angle heading_2 - heading_1 "
           "must be in (0, 2 pi))";
  return {};
}

bool ReadWallConfig(const YAML::Node& node, const std::string& source, WallConfig* config,
                    std::string* error, const std::string& prefix) {
  if (!node.IsMap()) {
    *error = source + ": " + (prefix.empty() ? std::string("wall") : prefix) +
             ": expected a map of keys";
    return false;
  }
  const std::string dot = prefix.empty() ? std::string() : prefix + ".";
  // A section for another type than the one chosen is a mistake, say so.
  std::string type = config->type;
  if (node["type"] && node["type"].IsScalar()) type = node["type"].Scalar();
  for (const char* t : kTypes) {
    if (type != t && node[t]) {
      const YAML::Node key = [&] {
        for (const auto& kv : node)
          if (kv.first.as<std::string>("") == t) return kv.first;
        return node[t];
      }();
      std::ostringstream s;
      s << source;
      if (key.Mark().line >= 0) s << ":" << key.Mark().line + 1;
      s << ": " << dot << t << ": section does not match type '" << type << "'";
      *error = s.str();
      return false;
    }
  }
  // Size the vertex list from the file, so the fixed-width reader can fill it.
  if (type == "polyline" && node["polyline"] && node["polyline"].IsMap()) {
    const YAML::Node v = node["polyline"]["vertices_m"];
    if (v && v.IsSequence()) {
      const bool nested = v.size() > 0 && v[0].IsSequence();
      config->polyline.vertices_m.resize(nested ? v.size() : v.size() / 2, 2);
    }
  }
  return config::ReadStruct(node, source, config, error, prefix);
}

bool ParseWallConfig(const std::string& yaml_text, const std::string& source,
                     WallConfig* config, std::string* error) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    *error =
        source + ":" + std::to_string(e.mark.line + 1) + ": not valid YAML: " + e.msg;
    return false;
  }
  if (root.IsNull()) return config->IsValid(error);
  return ReadWallConfig(root, source, config, error);
}

bool LoadWallConfig(const std::string& path, WallConfig* config, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = path + ": cannot open the wall file";
    return false;
  }
  std::stringstream text;
  text << in.rdbuf();
  return ParseWallConfig(text.str(), std::filesystem::path(path).filename().string(),
                         config, error);
}

std::string WallConfigToYaml(const WallConfig& config) {
  return config::WriteStruct(config);
}

}  // namespace feeler::geometry
