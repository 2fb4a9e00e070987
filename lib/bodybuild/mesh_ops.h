#pragma once
// Triangle-mesh operations used to build the open body model: iso-surface
// extraction from a sampled signed field, Taubin smoothing, quadric-error
// decimation and the checks the model must pass (closed 2-manifold,
// consistent orientation, no degenerate faces, positive volume, point
// containment). Eigen only, torch-free.

#include <Eigen/Core>

#include <cstdint>
#include <functional>
#include <vector>

namespace mshape::body {

// Vertices [V,3] (metres) and faces [F,3] (vertex ids, counter-clockwise seen
// from outside, so right-hand normals point outward).
struct TriMesh {
  Eigen::MatrixXd vertices;
  Eigen::MatrixXi faces;
  int num_vertices() const { return static_cast<int>(vertices.rows()); }
  int num_faces() const { return static_cast<int>(faces.rows()); }
};

// A scalar field sampled on a regular grid: node (i,j,k) is at
// origin + spacing*(i,j,k); value index i + nx*(j + ny*k). Negative inside.
struct ScalarGrid {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double spacing = 0.01;
  int nx = 0, ny = 0, nz = 0;
  std::vector<float> values;
};

// Zero level set of `grid` by marching tetrahedra on the Freudenthal (6-tet)
// split of every cell. The result is a closed, consistently oriented
// 2-manifold (normals toward positive values) whenever the surface does not
// touch the grid border; nodes with value exactly 0 count as outside. Only the
// largest connected component is kept.
TriMesh marching_tetrahedra(const ScalarGrid& grid);

struct DecimateOptions {
  int target_vertices = 6000;
  // Weight of the squared edge length added to the quadric error, relative to
  // the squared mean edge length; keeps triangles well shaped in flat areas.
  double length_weight = 0.05;
  // A collapse is refused if a resulting face has quality (4*sqrt(3)*area /
  // sum of squared edge lengths; 1 = equilateral) below this and below the
  // worst quality it replaces, or if a face normal turns by more than ~78°.
  double min_quality = 0.25;
  void check() const;
};

// Edge-collapse decimation with quadric error metrics (Garland & Heckbert),
// guarded by the link condition so a closed manifold stays a closed manifold.
TriMesh decimate_qem(const TriMesh& mesh, const DecimateOptions& opt);

// Edge flips that raise the smaller minimum angle of an edge's two faces,
// only across nearly flat edges (dihedral below max_dihedral_deg) and never
// lowering a vertex's valence below 4; the mesh stays a closed, consistently
// oriented manifold. Returns the number of flips.
int improve_by_flips(TriMesh& mesh, int max_passes = 8, double max_dihedral_deg = 20.0);

using ScalarField = std::function<double(const Eigen::Vector3d&)>;
using VectorField = std::function<Eigen::Vector3d(const Eigen::Vector3d&)>;
// Alternates tangential Laplacian relaxation (evens out triangle shapes) and
// Newton projection onto the zero level set of `field` (restores the exact
// surface); a step that would flip or collapse a face is undone for that
// face's vertices.
void relax_onto_surface(TriMesh& mesh, const ScalarField& field, const VectorField& gradient,
                        int iterations, double step = 0.5);

// Taubin lambda|mu smoothing with the uniform Laplacian (shrink-free).
void taubin_smooth(TriMesh& mesh, int iterations, double lambda = 0.5, double mu = -0.53);

// Per-vertex neighbour lists (sorted, unique).
std::vector<std::vector<int>> vertex_neighbors(const Eigen::MatrixXi& faces, int num_vertices);

struct MeshReport {
  bool edge_manifold = false;          // every undirected edge in exactly two faces
  bool consistently_oriented = false;  // every directed edge once, its reverse once
  int components = 0;                  // connected components (by shared vertices)
  int unused_vertices = 0;             // vertices in no face
  int euler_characteristic = 0;        // V - E + F (2 for a sphere)
  double min_area = 0.0;               // m^2
  double min_angle_deg = 0.0;
  double volume = 0.0;  // signed, m^3 (positive when outward)
};
MeshReport check_mesh(const Eigen::MatrixXd& vertices, const Eigen::MatrixXi& faces);

// Signed volume by the divergence theorem, m^3.
double signed_volume(const Eigen::MatrixXd& vertices, const Eigen::MatrixXi& faces);

// Generalised winding number of a closed mesh about `p` (1 inside, 0 outside
// for an outward-oriented closed surface), by summing signed solid angles.
double winding_number(const Eigen::MatrixXd& vertices, const Eigen::MatrixXi& faces,
                      const Eigen::Vector3d& p);

}  // namespace mshape::body
