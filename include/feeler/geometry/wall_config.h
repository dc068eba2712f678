// The description of a simulated wall, as written in scenario files (`wall:`)
// and in a log's truth/wall.yaml (docs/LOG_FORMAT.md).
//
// All positions are in W (docs/SYSTEM.md §2: z up), in metres; angles in rad,
// counter-clockwise about +z. "Water side" is where the tip sphere moves;
// normals point out of the wall, into the water. The map holds `type`, one
// section named after the type, and (analytic walls) `extent`:
//
//   type: plane                    # the surface n·(p − point_m) = 0
//   plane:
//     point_m: [0.0, 0.0, 0.0]
//     normal: [-1.0, 0.0, 0.0]     # into the water (normalised on use)
//
//   type: polyline                 # vertical wall through a 2-D path, extruded in z
//   polyline:
//     vertices_m: [[0, -1], [0, 0], [0.5, 1]]   # (x, y); the water is on the LEFT
//     z_min_m: -2.0                # when walking from the first vertex to the last;
//     z_max_m: 0.0                 # the first and last segments continue as rays.
//                                  # The solid is bounded by z_min_m..z_max_m.
//   type: cylinder                 # vertical pillar, water outside
//   cylinder:
//     center_m: [1.0, 0.0]
//     radius_m: 0.25
//     z_min_m: -2.0                # solid between z_min_m and z_max_m (flat caps)
//     z_max_m: 0.0
//
//   type: corner                   # two vertical half-planes through a vertical edge
//   corner:
//     vertex_m: [0.0, 0.0]
//     heading_1_rad: 3.14159       # directions in which the two walls leave the
//     heading_2_rad: -1.5708       # edge; the water fills the sector swept CCW from
//                                  # heading_1 to heading_2. Opening < pi: inner
//                                  # (concave, pool-corner) corner; > pi: outer.
//   type: corrugated               # n·(p − point) = A sin(2π s/λ + φ),
//   corrugated:                    # s = along·(p − point) (along made ⟂ normal)
//     point_m: [0, 0, 0]
//     normal: [-1, 0, 0]
//     along: [0, 1, 0]
//     amplitude_m: 0.02
//     wavelength_m: 0.3
//     phase_rad: 0.0
//
//   type: step                     # a plane; for s >= step_at_m the surface is
//   step:                          # offset by height_m along the normal (into the
//     point_m: [0, 0, 0]           # water for height_m > 0), with a sharp step face.
//     normal: [-1, 0, 0]
//     along: [0, 1, 0]
//     step_at_m: 0.0
//     height_m: 0.05
//
//   type: mesh                     # a triangle mesh (PLY, faces CCW seen from the
//   mesh:                          # water); p_W = Rz(yaw_rad) p_file + translation_m
//     file: rough_quay_wall.ply    # relative to the scenario's directory, else to
//     transform:                   # data/walls/; or absolute
//       translation_m: [0, 0, 0]
//       yaw_rad: 0.0
//
//   extent:                        # analytic walls: what ToMesh() covers
//     along_m: [-1.5, 1.5]         # along the wall from its reference point (plane,
//                                  # corrugated, step: point_m along the horizontal
//                                  # tangent resp. `along`; corner: arc length from
//                                  # the vertex, < 0 on wall 2, > 0 on wall 1)
//     z_m: [-2.0, 0.0]             # height range (absolute z for vertical walls)
//     tolerance_m: 5.0e-5          # max distance mesh <-> curved surface
//     max_edge_m: 0.25             # longest triangle edge on flat parts
//   (polyline and cylinder are meshed over their own vertices and z range; only
//   tolerance_m and max_edge_m apply to them. mesh walls take no extent.)
//
// Reading is strict (config/archive.h): unknown keys, a section for another type,
// wrong types and out-of-range values are errors naming file:line: key: reason.
#pragma once

#include <Eigen/Core>
#include <string>

#include "feeler/config/archive.h"

namespace YAML {
class Node;
}

namespace feeler::geometry {

/// Geometric rules that the field constraints cannot express; each returns an
/// empty string when the value is acceptable, else the reason.
std::string CheckNormal(const Eigen::Vector3d& normal);
std::string CheckAlong(const Eigen::Vector3d& along, const Eigen::Vector3d& normal);
std::string CheckPolyline(const Eigen::Matrix<double, Eigen::Dynamic, 2>& vertices_m);
std::string CheckCornerHeadings(double heading_1_rad, double heading_2_rad);

struct PlaneWallConfig {
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();   ///< A point of the surface.
  Eigen::Vector3d normal = Eigen::Vector3d(-1, 0, 0);  ///< Into the water.

  template <typename A>
  void Serialize(A* a) {
    a->Visit("point_m", &point_m);
    a->Visit("normal", &normal);
    config::RequireIfValidating(a, CheckNormal(normal).empty(), "normal",
                                CheckNormal(normal));
  }
};

struct PolylineWallConfig {
  /// Rows (x, y), at least two, water on the left walking first -> last.
  Eigen::Matrix<double, Eigen::Dynamic, 2> vertices_m =
      (Eigen::Matrix<double, 2, 2>() << 0, -1.5, 0, 1.5).finished();
  double z_min_m = -2.0;
  double z_max_m = 0.0;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("vertices_m", &vertices_m);
    a->Visit("z_min_m", &z_min_m);
    a->Visit("z_max_m", &z_max_m);
    config::RequireIfValidating(a, CheckPolyline(vertices_m).empty(), "vertices_m",
                                CheckPolyline(vertices_m));
    config::RequireIfValidating(a, z_max_m > z_min_m, "z_max_m", "must be > z_min_m");
  }
};

struct CylinderWallConfig {
  Eigen::Vector2d center_m = Eigen::Vector2d(0.5, 0.0);  ///< Axis (x, y).
  double radius_m = 0.25;
  double z_min_m = -2.0;
  double z_max_m = 0.0;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("center_m", &center_m);
    a->Visit("radius_m", &radius_m, config::Positive());
    a->Visit("z_min_m", &z_min_m);
    a->Visit("z_max_m", &z_max_m);
    config::RequireIfValidating(a, z_max_m > z_min_m, "z_max_m", "must be > z_min_m");
  }
};

struct CornerWallConfig {
  Eigen::Vector2d vertex_m = Eigen::Vector2d::Zero();  ///< The edge (x, y).
  double heading_1_rad = 3.14159265358979323846;       ///< Wall 1 leaves the edge.
  double heading_2_rad = -1.57079632679489661923;      ///< Wall 2; water CCW 1 -> 2.

  template <typename A>
  void Serialize(A* a) {
    a->Visit("vertex_m", &vertex_m);
    a->Visit("heading_1_rad", &heading_1_rad);
    a->Visit("heading_2_rad", &heading_2_rad);
    const std::string why = CheckCornerHeadings(heading_1_rad, heading_2_rad);
    config::RequireIfValidating(a, why.empty(), "heading_2_rad", why);
  }
};

struct CorrugatedWallConfig {
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d(-1, 0, 0);  ///< Mean plane, into the water.
  Eigen::Vector3d along = Eigen::Vector3d(0, 1, 0);    ///< Direction of the waves.
  double amplitude_m = 0.02;
  double wavelength_m = 0.3;
  double phase_rad = 0.0;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("point_m", &point_m);
    a->Visit("normal", &normal);
    a->Visit("along", &along);
    a->Visit("amplitude_m", &amplitude_m, config::NonNegative());
    a->Visit("wavelength_m", &wavelength_m, config::Positive());
    a->Visit("phase_rad", &phase_rad);
    config::RequireIfValidating(a, CheckNormal(normal).empty(), "normal",
                                CheckNormal(normal));
    config::RequireIfValidating(a, CheckAlong(along, normal).empty(), "along",
                                CheckAlong(along, normal));
  }
};

struct StepWallConfig {
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d(-1, 0, 0);  ///< Into the water.
  Eigen::Vector3d along = Eigen::Vector3d(0, 1, 0);    ///< Across the step.
  double step_at_m = 0.0;  ///< Position of the step face along `along`.
  double height_m = 0.05;  ///< Offset for s >= step_at_m, along the normal.

  template <typename A>
  void Serialize(A* a) {
    a->Visit("point_m", &point_m);
    a->Visit("normal", &normal);
    a->Visit("along", &along);
    a->Visit("step_at_m", &step_at_m);
    a->Visit("height_m", &height_m);
    config::RequireIfValidating(a, CheckNormal(normal).empty(), "normal",
                                CheckNormal(normal));
    config::RequireIfValidating(a, CheckAlong(along, normal).empty(), "along",
                                CheckAlong(along, normal));
  }
};

struct MeshWallConfig {
  struct Transform {
    Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();
    double yaw_rad = 0.0;
    template <typename A>
    void Serialize(A* a) {
      a->Visit("translation_m", &translation_m);
      a->Visit("yaw_rad", &yaw_rad);
    }
  };
  std::string file;  ///< PLY path (see the header comment for how it is found).
  Transform transform;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("file", &file);
    a->Visit("transform", &transform);
    config::RequireIfValidating(a, !file.empty(), "file", "must name a PLY file");
  }
};

struct WallExtent {
  Eigen::Vector2d along_m = Eigen::Vector2d(-1.5, 1.5);
  Eigen::Vector2d z_m = Eigen::Vector2d(-2.0, 0.0);
  double tolerance_m = 5e-5;
  double max_edge_m = 0.25;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("along_m", &along_m);
    a->Visit("z_m", &z_m);
    a->Visit("tolerance_m", &tolerance_m, config::InRange(1e-7, 0.1));
    a->Visit("max_edge_m", &max_edge_m, config::InRange(1e-3, 1e3));
    config::RequireIfValidating(a, along_m[1] > along_m[0], "along_m",
                                "must be [min, max] with max > min");
    config::RequireIfValidating(a, z_m[1] > z_m[0], "z_m",
                                "must be [min, max] with max > min");
  }
};

struct WallConfig {
  std::string type = "plane";  ///< plane|polyline|cylinder|corner|corrugated|step|mesh.
  PlaneWallConfig plane;
  PolylineWallConfig polyline;
  CylinderWallConfig cylinder;
  CornerWallConfig corner;
  CorrugatedWallConfig corrugated;
  StepWallConfig step;
  MeshWallConfig mesh;
  WallExtent extent;

  // Only the section of the current type (and `extent` for analytic walls) is
  // part of the file: the reader rejects the others as unknown keys, and the
  // writer leaves them out.
  template <typename A>
  void Serialize(A* a) {
    a->Visit("type", &type,
             config::OneOf({"plane", "polyline", "cylinder", "corner", "corrugated",
                            "step", "mesh"}));
    if (type == "plane") a->Visit("plane", &plane);
    if (type == "polyline") a->Visit("polyline", &polyline);
    if (type == "cylinder") a->Visit("cylinder", &cylinder);
    if (type == "corner") a->Visit("corner", &corner);
    if (type == "corrugated") a->Visit("corrugated", &corrugated);
    if (type == "step") a->Visit("step", &step);
    if (type == "mesh") a->Visit("mesh", &mesh);
    if (type != "mesh") a->Visit("extent", &extent);
  }
  bool IsValid(std::string* error) const { return config::ValidateStruct(*this, error); }
};

/// Reads a wall map (the top level of a wall file, or a scenario's `wall:` node)
/// into `*config`, starting from the values already in it. Use this rather than
/// config::ReadStruct: it also sizes the polyline's vertex list from the file.
/// `prefix` is prepended to key paths in messages ("wall" -> "wall.type").
/// Returns false with a one-line `*error` ("scenario.yaml:4: wall.cylinder.radius_m:
/// must be > 0, got -1").
bool ReadWallConfig(const YAML::Node& node, const std::string& source, WallConfig* config,
                    std::string* error, const std::string& prefix = {});

/// The same from YAML text; `source` names it in messages.
bool ParseWallConfig(const std::string& yaml_text, const std::string& source,
                     WallConfig* config, std::string* error);

/// The same from a file (messages name the file).
bool LoadWallConfig(const std::string& path, WallConfig* config, std::string* error);

/// YAML text of the config (type, its section, extent), readable by the above.
std::string WallConfigToYaml(const WallConfig& config);

}  // namespace feeler::geometry
