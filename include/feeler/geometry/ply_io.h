// PLY (Stanford polygon file) reading and writing of triangle meshes.
//
// Reads `format ascii 1.0`, `binary_little_endian 1.0` and `binary_big_endian 1.0`
// with the standard header: an `element vertex` with float or double (or any
// other scalar type) `x`, `y`, `z` properties, and an `element face` with a list
// property `vertex_indices` (or `vertex_index`) of any integer count and index
// types. Other properties and elements (normals, colours, edges, ...) are skipped.
// Polygons with more than three vertices are split into a triangle fan.
//
// Writes the minimal header that PCL's, MeshLab's and Open3D's readers accept:
//   ply / format ... 1.0 / comment ... / element vertex N / property double x,y,z /
//   element face M / property list uchar int vertex_indices / end_header
//
// Errors (unreadable file, malformed header, truncated data, index out of range)
// return false with a one-line message that starts with the file name, e.g.
//   wall.ply:7: element face: expected a list property vertex_indices
// and never abort.
#pragma once

#include <string>

#include "feeler/geometry/triangle_mesh.h"

namespace feeler::geometry {

enum class PlyFormat { kAscii, kBinaryLittleEndian };

struct PlyWriteOptions {
  PlyFormat format = PlyFormat::kBinaryLittleEndian;
  bool double_precision = true;  ///< Vertex coordinates as double (else float).
  std::string comment;           ///< Optional header comment (one line).
};

/// Reads `path` into `*mesh` (replacing its contents). Returns false and sets
/// `*error` on any problem; `*mesh` is then unspecified.
bool ReadPly(const std::string& path, TriangleMesh* mesh, std::string* error);

/// The same from the bytes of a file; `source_name` stands for the file name in
/// messages.
bool ParsePly(const std::string& bytes, const std::string& source_name,
              TriangleMesh* mesh, std::string* error);

/// Writes `mesh` to `path`. Returns false with `*error` set if the file cannot
/// be written or the mesh is invalid (TriangleMesh::IsValid).
bool WritePly(const std::string& path, const TriangleMesh& mesh, std::string* error,
              const PlyWriteOptions& options = PlyWriteOptions());

/// The bytes WritePly would write (the mesh must be valid).
std::string PlyToString(const TriangleMesh& mesh,
                        const PlyWriteOptions& options = PlyWriteOptions());

}  // namespace feeler::geometry
