#pragma once
// Triangle-mesh files: Wavefront OBJ (text) and PLY (binary little-endian),
// written atomically (core/fs.h: temporary name + fsync + rename; parent
// folders created), torch-free.
//
// Geometry: vertices [V,3] float32 (metres, any frame; the project writes the
// SMPL body frame, y up), faces [F,3] int32 vertex ids (0-based in memory;
// OBJ's 1-based ids are written), counter-clockwise seen from outside.
// Optional per-vertex colours [V,3] float32 RGB in [0,1] (clamped): PLY stores
// them as uchar red/green/blue properties, OBJ as the common "v x y z r g b"
// extension that MeshLab, Blender and Open3D read.

#include <cstdint>
#include <string>
#include <vector>

namespace mshape::io {

struct MeshView {
  const float* vertices = nullptr;  // [V,3]
  int64_t num_vertices = 0;
  const int32_t* faces = nullptr;  // [F,3]
  int64_t num_faces = 0;
  const float* colours = nullptr;  // [V,3] RGB in [0,1], or null
};

// Both throw mshape::Error naming the path (unwritable) or the argument at
// fault (a face index out of range, a null pointer with a non-zero count).
// `comment` is written as header comment lines (OBJ "# ...", PLY "comment ...").
void save_obj(const std::string& path, const MeshView& mesh, const std::string& comment = "");
void save_ply(const std::string& path, const MeshView& mesh, const std::string& comment = "");

// A mesh read back from either format (for tests and tools): vertices,
// faces (triangles; polygons are fan-triangulated) and colours if present.
struct MeshData {
  std::vector<float> vertices;  // [V,3]
  std::vector<int32_t> faces;   // [F,3]
  std::vector<float> colours;   // [V,3] or empty
  int64_t num_vertices() const { return int64_t(vertices.size() / 3); }
  int64_t num_faces() const { return int64_t(faces.size() / 3); }
};
// Reads OBJ (v / f lines; "f a/b/c" forms and negative ids accepted) and
// binary little-endian or ASCII PLY with float/double x,y,z, optional uchar
// colours and a uchar/int list of int/uint vertex indices. Throws
// mshape::Error naming the file and line/element at fault.
MeshData load_obj(const std::string& path);
MeshData load_ply(const std::string& path);

}  // namespace mshape::io
