#include "io/mesh.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"

namespace mshape::io {

namespace {

void check_mesh(const std::string& path, const MeshView& m) {
  MSHAPE_CHECK(m.num_vertices >= 0 && m.num_faces >= 0, path, ": negative vertex or face count");
  MSHAPE_CHECK(m.num_vertices == 0 || m.vertices, path, ": vertices pointer is null");
  MSHAPE_CHECK(m.num_faces == 0 || m.faces, path, ": faces pointer is null");
  for (int64_t i = 0; i < 3 * m.num_faces; ++i)
    MSHAPE_CHECK(m.faces[i] >= 0 && m.faces[i] < m.num_vertices, path, ": face ", i / 3,
                 " has vertex id ", m.faces[i], " outside [0, ", m.num_vertices, ")");
}

uint8_t to_byte(float c) {
  if (!(c > 0)) return 0;  // also NaN
  if (c >= 1) return 255;
  return uint8_t(std::lround(c * 255.f));
}

void comment_lines(std::string& out, const std::string& prefix, const std::string& comment) {
  std::istringstream in(comment);
  std::string line;
  while (std::getline(in, line)) out += prefix + line + "\n";
}

// %.9g round-trips float32 exactly.
void append_float(std::string& out, float x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", double(x));
  out += buf;
}

}  // namespace

void save_obj(const std::string& path, const MeshView& m, const std::string& comment) {
  check_mesh(path, m);
  std::string out;
  out.reserve(size_t(m.num_vertices) * 40 + size_t(m.num_faces) * 24 + 256);
  comment_lines(out, "# ", comment);
  for (int64_t v = 0; v < m.num_vertices; ++v) {
    out += "v";
    for (int c = 0; c < 3; ++c) {
      out += ' ';
      append_float(out, m.vertices[3 * v + c]);
    }
    if (m.colours)
      for (int c = 0; c < 3; ++c) {
        out += ' ';
        append_float(out, std::clamp(m.colours[3 * v + c], 0.f, 1.f));
      }
    out += '\n';
  }
  for (int64_t f = 0; f < m.num_faces; ++f) {
    out += "f " + std::to_string(m.faces[3 * f] + 1) + " " +
           std::to_string(m.faces[3 * f + 1] + 1) + " " + std::to_string(m.faces[3 * f + 2] + 1) +
           "\n";
  }
  write_file_atomic(path, out);
}

void save_ply(const std::string& path, const MeshView& m, const std::string& comment) {
  check_mesh(path, m);
  std::string header = "ply\nformat binary_little_endian 1.0\n";
  comment_lines(header, "comment ", comment);
  header += "element vertex " + std::to_string(m.num_vertices) + "\n";
  header += "property float x\nproperty float y\nproperty float z\n";
  if (m.colours) header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  header += "element face " + std::to_string(m.num_faces) + "\n";
  header += "property list uchar int vertex_indices\nend_header\n";
  const size_t vsize = 12 + (m.colours ? 3 : 0);
  std::string out = header;
  out.resize(header.size() + vsize * size_t(m.num_vertices) + 13 * size_t(m.num_faces));
  char* p = out.data() + header.size();
  // Little-endian hosts only (x86-64, arm64): the bytes are copied as they are.
  static_assert(sizeof(float) == 4 && sizeof(int32_t) == 4, "32-bit float and int expected");
  for (int64_t v = 0; v < m.num_vertices; ++v) {
    std::memcpy(p, m.vertices + 3 * v, 12);
    p += 12;
    if (m.colours)
      for (int c = 0; c < 3; ++c) *p++ = char(to_byte(m.colours[3 * v + c]));
  }
  for (int64_t f = 0; f < m.num_faces; ++f) {
    *p++ = 3;
    std::memcpy(p, m.faces + 3 * f, 12);
    p += 12;
  }
  write_file_atomic(path, out);
}

MeshData load_obj(const std::string& path) {
  const std::string text = read_text_file(path);
  MeshData m;
  std::istringstream in(text);
  std::string line;
  int64_t lineno = 0;
  bool has_colour = false;
  while (std::getline(in, line)) {
    ++lineno;
    std::istringstream ls(line);
    std::string tag;
    if (!(ls >> tag) || tag[0] == '#') continue;
    if (tag == "v") {
      double x[6];
      int n = 0;
      while (n < 6 && ls >> x[n]) ++n;
      MSHAPE_CHECK(n == 3 || n == 6, path, ":", lineno, ": expected 3 or 6 numbers after 'v'");
      for (int c = 0; c < 3; ++c) m.vertices.push_back(float(x[c]));
      if (n == 6) {
        has_colour = true;
        for (int c = 3; c < 6; ++c) m.colours.push_back(float(x[c]));
      }
    } else if (tag == "f") {
      std::vector<int32_t> ids;
      std::string tok;
      while (ls >> tok) {
        long id = 0;
        try {
          id = std::stol(tok.substr(0, tok.find('/')));
        } catch (const std::exception&) {
          fail(path, ":", lineno, ": bad face vertex '", tok, "'");
        }
        const long nv = long(m.vertices.size() / 3);
        id = id < 0 ? nv + id : id - 1;
        MSHAPE_CHECK(id >= 0 && id < nv, path, ":", lineno, ": face vertex ", tok,
                     " refers to a vertex not defined before it");
        ids.push_back(int32_t(id));
      }
      MSHAPE_CHECK(ids.size() >= 3, path, ":", lineno, ": a face needs at least 3 vertices");
      for (size_t k = 1; k + 1 < ids.size(); ++k) {
        m.faces.push_back(ids[0]);
        m.faces.push_back(ids[k]);
        m.faces.push_back(ids[k + 1]);
      }
    }
  }
  MSHAPE_CHECK(!has_colour || m.colours.size() == m.vertices.size(), path,
               ": colours given for some vertices only");
  return m;
}

namespace {

struct PlyProp {
  std::string name, type, count_type;  // count_type non-empty for lists
};
struct PlyElement {
  std::string name;
  int64_t count = 0;
  std::vector<PlyProp> props;
};

int type_size(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32")
    return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

double read_binary(const char* p, const std::string& t) {
  auto get = [p](auto x) {
    std::memcpy(&x, p, sizeof x);
    return double(x);
  };
  if (t == "char" || t == "int8") return get(int8_t());
  if (t == "uchar" || t == "uint8") return get(uint8_t());
  if (t == "short" || t == "int16") return get(int16_t());
  if (t == "ushort" || t == "uint16") return get(uint16_t());
  if (t == "int" || t == "int32") return get(int32_t());
  if (t == "uint" || t == "uint32") return get(uint32_t());
  if (t == "float" || t == "float32") return get(float());
  return get(double());
}

}  // namespace

MeshData load_ply(const std::string& path) {
  const std::vector<unsigned char> bytes = read_file(path);
  const std::string all(bytes.begin(), bytes.end());
  const size_t end = all.find("end_header\n");
  MSHAPE_CHECK(all.rfind("ply\n", 0) == 0 && end != std::string::npos, path,
               ": not a PLY file (no 'ply' / 'end_header')");
  std::istringstream hs(all.substr(0, end));
  std::string line, format;
  std::vector<PlyElement> elements;
  while (std::getline(hs, line)) {
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    if (tag == "format") {
      ls >> format;
    } else if (tag == "element") {
      PlyElement e;
      ls >> e.name >> e.count;
      MSHAPE_CHECK(e.count >= 0, path, ": bad element count in '", line, "'");
      elements.push_back(e);
    } else if (tag == "property") {
      MSHAPE_CHECK(!elements.empty(), path, ": property before any element");
      PlyProp p;
      ls >> p.type;
      if (p.type == "list") ls >> p.count_type >> p.type;
      ls >> p.name;
      MSHAPE_CHECK(type_size(p.type) > 0 && (p.count_type.empty() || type_size(p.count_type) > 0),
                   path, ": unknown property type in '", line, "'");
      elements.back().props.push_back(p);
    }
  }
  MSHAPE_CHECK(format == "binary_little_endian" || format == "ascii", path, ": PLY format '",
               format, "' not supported (binary_little_endian or ascii)");
  const bool binary = format == "binary_little_endian";
  const char* p = all.data() + end + 11;
  const char* stop = all.data() + all.size();
  std::istringstream text(binary ? std::string() : all.substr(end + 11));
  auto next = [&](const std::string& type, const char* what) -> double {
    if (!binary) {
      double x;
      MSHAPE_CHECK(bool(text >> x), path, ": truncated ascii data in ", what);
      return x;
    }
    const int n = type_size(type);
    MSHAPE_CHECK(stop - p >= n, path, ": truncated binary data in ", what);
    const double x = read_binary(p, type);
    p += n;
    return x;
  };
  MeshData m;
  for (const auto& e : elements) {
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    bool colours = false;
    for (const auto& pr : e.props) colours = colours || (is_vertex && pr.name == "red");
    for (int64_t i = 0; i < e.count; ++i) {
      float xyz[3] = {0, 0, 0}, rgb[3] = {0, 0, 0};
      for (const auto& pr : e.props) {
        if (!pr.count_type.empty()) {
          const int64_t n = int64_t(next(pr.count_type, e.name.c_str()));
          std::vector<int32_t> ids;
          for (int64_t k = 0; k < n; ++k) ids.push_back(int32_t(next(pr.type, e.name.c_str())));
          if (is_face && (pr.name == "vertex_indices" || pr.name == "vertex_index")) {
            MSHAPE_CHECK(n >= 3, path, ": face ", i, " has fewer than 3 vertices");
            for (int64_t k = 1; k + 1 < n; ++k) {
              m.faces.push_back(ids[0]);
              m.faces.push_back(ids[k]);
              m.faces.push_back(ids[k + 1]);
            }
          }
          continue;
        }
        const double x = next(pr.type, e.name.c_str());
        if (!is_vertex) continue;
        if (pr.name == "x") xyz[0] = float(x);
        if (pr.name == "y") xyz[1] = float(x);
        if (pr.name == "z") xyz[2] = float(x);
        const float c = pr.type == "uchar" || pr.type == "uint8" ? float(x / 255.0) : float(x);
        if (pr.name == "red") rgb[0] = c;
        if (pr.name == "green") rgb[1] = c;
        if (pr.name == "blue") rgb[2] = c;
      }
      if (is_vertex) {
        m.vertices.insert(m.vertices.end(), xyz, xyz + 3);
        if (colours) m.colours.insert(m.colours.end(), rgb, rgb + 3);
      }
    }
  }
  for (int32_t id : m.faces)
    MSHAPE_CHECK(id >= 0 && id < m.num_vertices(), path, ": face vertex id ", id, " out of range");
  return m;
}

}  // namespace mshape::io
