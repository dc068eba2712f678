#include "feeler/geometry/ply_io.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

namespace feeler::geometry {
namespace {

enum class Scalar { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ParseScalar(const std::string& s, Scalar* out) {
  static const struct {
    const char* name;
    Scalar type;
  } kNames[] = {{"char", Scalar::kInt8},      {"int8", Scalar::kInt8},
                {"uchar", Scalar::kUint8},    {"uint8", Scalar::kUint8},
                {"short", Scalar::kInt16},    {"int16", Scalar::kInt16},
                {"ushort", Scalar::kUint16},  {"uint16", Scalar::kUint16},
                {"int", Scalar::kInt32},      {"int32", Scalar::kInt32},
                {"uint", Scalar::kUint32},    {"uint32", Scalar::kUint32},
                {"float", Scalar::kFloat32},  {"float32", Scalar::kFloat32},
                {"double", Scalar::kFloat64}, {"float64", Scalar::kFloat64}};
  for (const auto& n : kNames) {
    if (s == n.name) {
      *out = n.type;
      return true;
    }
  }
  return false;
}

int SizeOf(Scalar t) {
  switch (t) {
    case Scalar::kInt8:
    case Scalar::kUint8:
      return 1;
    case Scalar::kInt16:
    case Scalar::kUint16:
      return 2;
    case Scalar::kInt32:
    case Scalar::kUint32:
    case Scalar::kFloat32:
      return 4;
    case Scalar::kFloat64:
      return 8;
  }
  return 1;
}

bool IsInteger(Scalar t) { return t != Scalar::kFloat32 && t != Scalar::kFloat64; }

struct Property {
  std::string name;
  bool is_list = false;
  Scalar count_type = Scalar::kUint8;  // Lists only.
  Scalar type = Scalar::kFloat32;      // Value type (list items for lists).
};

struct Element {
  std::string name;
  int64_t count = 0;
  int line = 0;
  std::vector<Property> properties;
};

bool HostIsLittleEndian() {
  const uint16_t one = 1;
  unsigned char b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

// Sequential reader over the body, ASCII or binary, with bounds checks.
class BodyReader {
 public:
  BodyReader(const std::string& bytes, size_t pos, int line, bool ascii, bool little)
      : bytes_(bytes),
        pos_(pos),
        line_(line),
        ascii_(ascii),
        swap_(little != HostIsLittleEndian()) {}

  // Reads one value of type `t` as a double. Returns false with `*why` set.
  bool Read(Scalar t, double* v, std::string* why) {
    return ascii_ ? ReadAscii(t, v, why) : ReadBinary(t, v, why);
  }
  int line() const { return line_; }
  bool ascii() const { return ascii_; }
  size_t remaining() const { return bytes_.size() - pos_; }

 private:
  bool ReadAscii(Scalar t, double* v, std::string* why) {
    while (pos_ < bytes_.size() &&
           std::isspace(static_cast<unsigned char>(bytes_[pos_]))) {
      if (bytes_[pos_] == '\n') ++line_;
      ++pos_;
    }
    if (pos_ >= bytes_.size()) {
      *why = "unexpected end of file";
      return false;
    }
    size_t end = pos_;
    while (end < bytes_.size() && !std::isspace(static_cast<unsigned char>(bytes_[end])))
      ++end;
    const std::string token = bytes_.substr(pos_, end - pos_);
    pos_ = end;
    char* stop = nullptr;
    errno = 0;
    const double x = std::strtod(token.c_str(), &stop);
    if (stop == token.c_str() || *stop != '\0' || errno == ERANGE) {
      *why = "expected a number, got '" + token + "'";
      return false;
    }
    if (IsInteger(t) && x != std::floor(x)) {
      *why = "expected an integer, got '" + token + "'";
      return false;
    }
    *v = x;
    return true;
  }

  template <typename T>
  T Get() {
    unsigned char buf[sizeof(T)];
    std::memcpy(buf, bytes_.data() + pos_, sizeof(T));
    if (swap_) std::reverse(buf, buf + sizeof(T));
    pos_ += sizeof(T);
    T x;
    std::memcpy(&x, buf, sizeof(T));
    return x;
  }

  bool ReadBinary(Scalar t, double* v, std::string* why) {
    if (remaining() < static_cast<size_t>(SizeOf(t))) {
      *why = "unexpected end of file (truncated binary data)";
      return false;
    }
    switch (t) {
      case Scalar::kInt8:
        *v = Get<int8_t>();
        break;
      case Scalar::kUint8:
        *v = Get<uint8_t>();
        break;
      case Scalar::kInt16:
        *v = Get<int16_t>();
        break;
      case Scalar::kUint16:
        *v = Get<uint16_t>();
        break;
      case Scalar::kInt32:
        *v = Get<int32_t>();
        break;
      case Scalar::kUint32:
        *v = Get<uint32_t>();
        break;
      case Scalar::kFloat32:
        *v = Get<float>();
        break;
      case Scalar::kFloat64:
        *v = Get<double>();
        break;
    }
    return true;
  }

  const std::string& bytes_;
  size_t pos_;
  int line_;
  bool ascii_;
  bool swap_;
};

std::vector<std::string> Split(const std::string& line) {
  std::istringstream s(line);
  std::vector<std::string> out;
  std::string w;
  while (s >> w) out.push_back(w);
  return out;
}

}  // namespace

bool ParsePly(const std::string& bytes, const std::string& source_name,
              TriangleMesh* mesh, std::string* error) {
  auto fail = [&](int line, const std::string& why) {
    *error = source_name + (line > 0 ? ":" + std::to_string(line) : std::string()) +
             ": " + why;
    return false;
  };
  // ---- header
  size_t pos = 0;
  int line_no = 0;
  auto next_line = [&](std::string* out) {
    if (pos >= bytes.size()) return false;
    size_t end = bytes.find('\n', pos);
    if (end == std::string::npos) end = bytes.size();
    *out = bytes.substr(pos, end - pos);
    if (!out->empty() && out->back() == '\r') out->pop_back();
    pos = std::min(end + 1, bytes.size());
    ++line_no;
    return true;
  };
  std::string line;
  if (!next_line(&line) || line != "ply")
    return fail(1, "not a PLY file (the first line must be 'ply')");
  bool have_format = false, ascii = false, little = true, ended = false;
  std::vector<Element> elements;
  while (next_line(&line)) {
    const std::vector<std::string> w = Split(line);
    if (w.empty()) continue;
    if (w[0] == "comment" || w[0] == "obj_info") continue;
    if (w[0] == "end_header") {
      ended = true;
      break;
    }
    if (w[0] == "format") {
      if (w.size() != 3) return fail(line_no, "malformed format line");
      if (w[1] == "ascii") {
        ascii = true;
      } else if (w[1] == "binary_little_endian") {
        little = true;
      } else if (w[1] == "binary_big_endian") {
        little = false;
      } else {
        return fail(line_no, "unknown format '" + w[1] + "'");
      }
      have_format = true;
    } else if (w[0] == "element") {
      if (w.size() != 3) return fail(line_no, "malformed element line");
      Element e;
      e.name = w[1];
      e.line = line_no;
      char* stop = nullptr;
      e.count = std::strtoll(w[2].c_str(), &stop, 10);
      if (*stop != '\0' || e.count < 0)
        return fail(line_no, "element " + e.name + ": bad count '" + w[2] + "'");
      elements.push_back(e);
    } else if (w[0] == "property") {
      if (elements.empty()) return fail(line_no, "property before any element");
      Property p;
      if (w.size() == 5 && w[1] == "list") {
        p.is_list = true;
        if (!ParseScalar(w[2], &p.count_type) || !ParseScalar(w[3], &p.type))
          return fail(line_no, "unknown property type in '" + line + "'");
        if (!IsInteger(p.count_type))
          return fail(line_no, "list count type must be an integer type");
        p.name = w[4];
      } else if (w.size() == 3) {
        if (!ParseScalar(w[1], &p.type))
          return fail(line_no, "unknown property type '" + w[1] + "'");
        p.name = w[2];
      } else {
        return fail(line_no, "malformed property line '" + line + "'");
      }
      elements.back().properties.push_back(p);
    } else {
      return fail(line_no, "unknown header keyword '" + w[0] + "'");
    }
  }
  if (!ended) return fail(0, "no end_header line");
  if (!have_format) return fail(0, "no format line in the header");

  // ---- which properties hold the geometry
  const Element* vertex_el = nullptr;
  const Element* face_el = nullptr;
  int ix = -1, iy = -1, iz = -1, iface = -1;
  for (const Element& e : elements) {
    if (e.name == "vertex") {
      if (vertex_el) return fail(e.line, "element vertex: given twice");
      vertex_el = &e;
      for (size_t i = 0; i < e.properties.size(); ++i) {
        const Property& p = e.properties[i];
        if (p.is_list) continue;
        if (p.name == "x") ix = static_cast<int>(i);
        if (p.name == "y") iy = static_cast<int>(i);
        if (p.name == "z") iz = static_cast<int>(i);
      }
      if (ix < 0 || iy < 0 || iz < 0)
        return fail(e.line, "element vertex: needs scalar properties x, y and z");
    } else if (e.name == "face") {
      if (face_el) return fail(e.line, "element face: given twice");
      face_el = &e;
      for (size_t i = 0; i < e.properties.size(); ++i) {
        const Property& p = e.properties[i];
        if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index"))
          iface = static_cast<int>(i);
      }
      if (iface < 0)
        return fail(e.line, "element face: expected a list property vertex_indices");
      if (!IsInteger(e.properties[iface].type))
        return fail(e.line, "element face: vertex indices must be integers");
    }
  }
  if (!vertex_el) return fail(0, "no element vertex in the header");
  if (!face_el) return fail(0, "no element face in the header");

  // ---- body
  mesh->vertices.clear();
  mesh->triangles.clear();
  BodyReader body(bytes, pos, line_no + 1, ascii, little);
  // Each element instance takes at least one byte (binary) or two (ASCII):
  // a count that cannot fit is a corrupt header, not an allocation.
  for (const Element& e : elements) {
    if (static_cast<uint64_t>(e.count) > body.remaining())
      return fail(e.line, "element " + e.name + ": count " + std::to_string(e.count) +
                              " exceeds the size of the file");
  }
  std::vector<int> poly;
  for (const Element& e : elements) {
    const bool is_vertex = &e == vertex_el, is_face = &e == face_el;
    if (is_vertex) mesh->vertices.reserve(e.count);
    if (is_face) mesh->triangles.reserve(e.count);
    for (int64_t k = 0; k < e.count; ++k) {
      Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
      std::string why;
      for (size_t i = 0; i < e.properties.size(); ++i) {
        const Property& p = e.properties[i];
        auto where = [&]() {
          return "element " + e.name + " " + std::to_string(k) + ", property " + p.name +
                 ": ";
        };
        if (!p.is_list) {
          double v;
          if (!body.Read(p.type, &v, &why))
            return fail(body.ascii() ? body.line() : 0, where() + why);
          if (is_vertex && static_cast<int>(i) == ix) xyz.x() = v;
          if (is_vertex && static_cast<int>(i) == iy) xyz.y() = v;
          if (is_vertex && static_cast<int>(i) == iz) xyz.z() = v;
          continue;
        }
        double count;
        if (!body.Read(p.count_type, &count, &why))
          return fail(body.ascii() ? body.line() : 0, where() + why);
        if (count < 0 || count > 1e6)
          return fail(body.ascii() ? body.line() : 0,
                      where() + "bad list length " + std::to_string(count));
        const bool indices = is_face && static_cast<int>(i) == iface;
        if (indices) poly.clear();
        for (int j = 0; j < static_cast<int>(count); ++j) {
          double v;
          if (!body.Read(p.type, &v, &why))
            return fail(body.ascii() ? body.line() : 0, where() + why);
          if (indices) {
            if (!(v >= 0 && v < static_cast<double>(vertex_el->count))) {
              // The value as read: it may not fit an integer (or be NaN).
              std::ostringstream value;
              value << v;
              return fail(body.ascii() ? body.line() : 0,
                          "face " + std::to_string(k) + ": vertex index " + value.str() +
                              " out of range [0, " +
                              std::to_string(vertex_el->count - 1) + "]");
            }
            poly.push_back(static_cast<int>(v));
          }
        }
        if (indices) {
          if (poly.size() < 3)
            return fail(body.ascii() ? body.line() : 0,
                        "face " + std::to_string(k) + ": a polygon needs at least 3 " +
                            "vertices, got " + std::to_string(poly.size()));
          for (size_t j = 1; j + 1 < poly.size(); ++j)
            mesh->triangles.emplace_back(poly[0], poly[j], poly[j + 1]);
        }
      }
      if (is_vertex) {
        if (!xyz.allFinite())
          return fail(body.ascii() ? body.line() : 0,
                      "vertex " + std::to_string(k) + ": not a finite position");
        mesh->vertices.push_back(xyz);
      }
    }
  }
  return true;
}

bool ReadPly(const std::string& path, TriangleMesh* mesh, std::string* error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = path + ": cannot open the PLY file";
    return false;
  }
  std::ostringstream s;
  s << in.rdbuf();
  return ParsePly(s.str(), std::filesystem::path(path).filename().string(), mesh, error);
}

std::string PlyToString(const TriangleMesh& mesh, const PlyWriteOptions& options) {
  const bool ascii = options.format == PlyFormat::kAscii;
  std::ostringstream out;
  out << "ply\n" << (ascii ? "format ascii 1.0\n" : "format binary_little_endian 1.0\n");
  if (!options.comment.empty()) {
    std::string c = options.comment;
    std::replace(c.begin(), c.end(), '\n', ' ');
    out << "comment " << c << "\n";
  }
  const char* type = options.double_precision ? "double" : "float";
  out << "element vertex " << mesh.vertices.size() << "\n"
      << "property " << type << " x\nproperty " << type << " y\nproperty " << type
      << " z\n"
      << "element face " << mesh.triangles.size() << "\n"
      << "property list uchar int vertex_indices\n"
      << "end_header\n";
  std::string data = out.str();
  if (ascii) {
    char buf[128];
    for (const Eigen::Vector3d& v : mesh.vertices) {
      if (options.double_precision)
        std::snprintf(buf, sizeof(buf), "%.17g %.17g %.17g\n", v.x(), v.y(), v.z());
      else
        std::snprintf(buf, sizeof(buf), "%.9g %.9g %.9g\n", static_cast<float>(v.x()),
                      static_cast<float>(v.y()), static_cast<float>(v.z()));
      data += buf;
    }
    for (const Eigen::Vector3i& t : mesh.triangles) {
      std::snprintf(buf, sizeof(buf), "3 %d %d %d\n", t[0], t[1], t[2]);
      data += buf;
    }
    return data;
  }
  const bool swap = !HostIsLittleEndian();
  auto put = [&](const auto& x) {
    char b[sizeof(x)];
    std::memcpy(b, &x, sizeof(x));
    if (swap) std::reverse(b, b + sizeof(x));
    data.append(b, sizeof(x));
  };
  for (const Eigen::Vector3d& v : mesh.vertices) {
    for (int k = 0; k < 3; ++k) {
      if (options.double_precision)
        put(v[k]);
      else
        put(static_cast<float>(v[k]));
    }
  }
  for (const Eigen::Vector3i& t : mesh.triangles) {
    put(static_cast<uint8_t>(3));
    for (int k = 0; k < 3; ++k) put(static_cast<int32_t>(t[k]));
  }
  return data;
}

bool WritePly(const std::string& path, const TriangleMesh& mesh, std::string* error,
              const PlyWriteOptions& options) {
  std::string why;
  if (!mesh.IsValid(&why)) {
    *error = path + ": refusing to write an invalid mesh: " + why;
    return false;
  }
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    *error = path + ": cannot open for writing";
    return false;
  }
  const std::string data = PlyToString(mesh, options);
  out.write(data.data(), static_cast<std::streamsize>(data.size()));
  out.close();
  if (!out) {
    *error = path + ": write failed";
    return false;
  }
  return true;
}

}  // namespace feeler::geometry
