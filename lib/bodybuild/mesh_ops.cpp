#include "bodybuild/mesh_ops.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <numeric>
#include <queue>
#include <unordered_map>

#include "core/error.h"

namespace mshape::body {

namespace {

using Vec3 = Eigen::Vector3d;

struct UnionFind {
  std::vector<int> p;
  explicit UnionFind(int n) : p(n) { std::iota(p.begin(), p.end(), 0); }
  int find(int a) {
    while (p[a] != a) a = p[a] = p[p[a]];
    return a;
  }
  void unite(int a, int b) { p[find(a)] = find(b); }
};

double tri_quality(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double area2 = (b - a).cross(c - a).norm();  // 2 * area
  const double l2 = (b - a).squaredNorm() + (c - b).squaredNorm() + (a - c).squaredNorm();
  if (l2 <= 0) return 0;
  return 2.0 * std::sqrt(3.0) * area2 / l2;  // 4*sqrt(3)*A / sum l^2
}

// Keeps the faces of the largest connected component and drops unused vertices.
TriMesh largest_component(const std::vector<Vec3>& pos,
                          const std::vector<std::array<int, 3>>& tris) {
  const int nv = static_cast<int>(pos.size());
  UnionFind uf(nv);
  for (const auto& t : tris) {
    uf.unite(t[0], t[1]);
    uf.unite(t[1], t[2]);
  }
  std::vector<int> count(nv, 0);
  for (const auto& t : tris) count[uf.find(t[0])]++;
  const int best = static_cast<int>(std::max_element(count.begin(), count.end()) - count.begin());
  std::vector<int> remap(nv, -1);
  int n = 0;
  std::vector<std::array<int, 3>> kept;
  for (const auto& t : tris) {
    if (uf.find(t[0]) != best) continue;
    std::array<int, 3> r;
    for (int k = 0; k < 3; ++k) {
      if (remap[t[k]] < 0) remap[t[k]] = n++;
      r[k] = remap[t[k]];
    }
    kept.push_back(r);
  }
  TriMesh out;
  out.vertices.resize(n, 3);
  for (int i = 0; i < nv; ++i)
    if (remap[i] >= 0) out.vertices.row(remap[i]) = pos[i].transpose();
  out.faces.resize(static_cast<int>(kept.size()), 3);
  for (size_t f = 0; f < kept.size(); ++f)
    for (int k = 0; k < 3; ++k) out.faces(static_cast<int>(f), k) = kept[f][k];
  return out;
}

}  // namespace

TriMesh marching_tetrahedra(const ScalarGrid& g) {
  MSHAPE_CHECK(g.nx >= 2 && g.ny >= 2 && g.nz >= 2,
               "marching_tetrahedra: grid needs >= 2 nodes per axis");
  MSHAPE_CHECK(static_cast<int64_t>(g.values.size()) == int64_t(g.nx) * g.ny * g.nz,
               "marching_tetrahedra: values size does not match grid dimensions");
  // Freudenthal split: six tetrahedra sharing the cell diagonal 0-7; corner
  // c = dx + 2 dy + 4 dz. Every edge goes from a corner to a bit-superset
  // corner, which is what makes the split conform across neighbouring cells.
  static const int kTets[6][4] = {{0, 1, 3, 7}, {0, 1, 5, 7}, {0, 2, 3, 7},
                                  {0, 2, 6, 7}, {0, 4, 5, 7}, {0, 4, 6, 7}};
  const int64_t sx = 1, sy = g.nx, sz = int64_t(g.nx) * g.ny;
  auto node_of = [&](int64_t base, int c) {
    return base + ((c & 1) ? sx : 0) + ((c & 2) ? sy : 0) + ((c & 4) ? sz : 0);
  };
  auto value = [&](int64_t n) {
    const float v = g.values[n];
    return v == 0.0f ? 1e-12 : static_cast<double>(v);
  };
  auto node_pos = [&](int64_t n) {
    const int64_t k = n / sz, j = (n % sz) / sy, i = n % sy;
    return Vec3(g.origin.x() + g.spacing * i, g.origin.y() + g.spacing * j,
                g.origin.z() + g.spacing * k);
  };

  std::vector<Vec3> pos;
  std::vector<std::array<int, 3>> tris;
  std::unordered_map<int64_t, int> edge_vertex;
  auto vertex_on = [&](int64_t base, int ca, int cb) {
    if (ca > cb) std::swap(ca, cb);
    const int64_t na = node_of(base, ca), nb = node_of(base, cb);
    const int64_t key = na * 8 + (ca ^ cb);
    auto it = edge_vertex.find(key);
    if (it != edge_vertex.end()) return it->second;
    const double fa = value(na), fb = value(nb);
    const double t = fa / (fa - fb);
    pos.push_back(node_pos(na) + t * (node_pos(nb) - node_pos(na)));
    const int id = static_cast<int>(pos.size()) - 1;
    edge_vertex.emplace(key, id);
    return id;
  };
  // Orientation is decided on the triangle through the edge midpoints, which
  // has the same vertex order as the real one but is never degenerate (the
  // real one is when the surface passes through a grid node).
  auto emit = [&](int a, int b, int c, const Vec3& ma, const Vec3& mb, const Vec3& mc,
                  const Vec3& out_dir) {
    const Vec3 n = (mb - ma).cross(mc - ma);
    if (n.dot(out_dir) < 0) std::swap(b, c);
    tris.push_back({a, b, c});
  };

  for (int k = 0; k + 1 < g.nz; ++k)
    for (int j = 0; j + 1 < g.ny; ++j)
      for (int i = 0; i + 1 < g.nx; ++i) {
        const int64_t base = i + sy * j + sz * k;
        double f[8];
        int inside_mask = 0;
        for (int c = 0; c < 8; ++c) {
          f[c] = value(node_of(base, c));
          if (f[c] < 0) inside_mask |= 1 << c;
        }
        if (inside_mask == 0 || inside_mask == 255) continue;
        for (const auto& tet : kTets) {
          int in[4], out[4], ni = 0, no = 0;
          for (int c : tet) (f[c] < 0 ? in[ni++] : out[no++]) = c;
          if (ni == 0 || no == 0) continue;
          Vec3 cin = Vec3::Zero(), cout = Vec3::Zero();
          for (int q = 0; q < ni; ++q) cin += node_pos(node_of(base, in[q])) / ni;
          for (int q = 0; q < no; ++q) cout += node_pos(node_of(base, out[q])) / no;
          const Vec3 dir = cout - cin;  // along the field gradient inside this tet
          auto mid = [&](int ca, int cb) {
            return Vec3(0.5 * (node_pos(node_of(base, ca)) + node_pos(node_of(base, cb))));
          };
          if (ni == 1 || no == 1) {
            const int lone = ni == 1 ? in[0] : out[0];
            const int* o = ni == 1 ? out : in;
            emit(vertex_on(base, lone, o[0]), vertex_on(base, lone, o[1]),
                 vertex_on(base, lone, o[2]), mid(lone, o[0]), mid(lone, o[1]), mid(lone, o[2]),
                 dir);
          } else {
            // Quad a-c, a-d, b-d, b-c (in = {a,b}, out = {c,d}).
            const int a = in[0], b = in[1], c = out[0], d = out[1];
            const int e0 = vertex_on(base, a, c), e1 = vertex_on(base, a, d);
            const int e2 = vertex_on(base, b, d), e3 = vertex_on(base, b, c);
            emit(e0, e1, e2, mid(a, c), mid(a, d), mid(b, d), dir);
            emit(e0, e2, e3, mid(a, c), mid(b, d), mid(b, c), dir);
          }
        }
      }
  MSHAPE_CHECK(!tris.empty(), "marching_tetrahedra: the field has no zero crossing");
  return largest_component(pos, tris);
}

void DecimateOptions::check() const {
  MSHAPE_CHECK(target_vertices >= 4, "DecimateOptions: target_vertices must be >= 4");
  MSHAPE_CHECK(length_weight >= 0, "DecimateOptions: length_weight must be >= 0");
  MSHAPE_CHECK(min_quality >= 0 && min_quality < 1,
               "DecimateOptions: min_quality must be in [0,1)");
}

TriMesh decimate_qem(const TriMesh& mesh, const DecimateOptions& opt) {
  opt.check();
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  std::vector<Vec3> pos(nv);
  for (int i = 0; i < nv; ++i) pos[i] = mesh.vertices.row(i).transpose();
  std::vector<std::array<int, 3>> tri(nf);
  for (int f = 0; f < nf; ++f) tri[f] = {mesh.faces(f, 0), mesh.faces(f, 1), mesh.faces(f, 2)};
  std::vector<char> face_alive(nf, 1), vert_alive(nv, 1);
  std::vector<std::vector<int>> vfaces(nv);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) vfaces[tri[f][k]].push_back(f);

  // Area-weighted plane quadrics.
  std::vector<Eigen::Matrix4d> Q(nv, Eigen::Matrix4d::Zero());
  double mean_len2 = 0;
  for (int f = 0; f < nf; ++f) {
    const Vec3 &a = pos[tri[f][0]], &b = pos[tri[f][1]], &c = pos[tri[f][2]];
    Vec3 n = (b - a).cross(c - a);
    const double area = 0.5 * n.norm();
    mean_len2 += (b - a).squaredNorm();
    if (area <= 0) continue;
    n.normalize();
    Eigen::Vector4d p(n.x(), n.y(), n.z(), -n.dot(a));
    const Eigen::Matrix4d K = area * p * p.transpose();
    for (int k = 0; k < 3; ++k) Q[tri[f][k]] += K;
  }
  mean_len2 /= std::max(nf, 1);
  // Edge-length term scaled to the length of the target mesh's edges, so that
  // it competes with the quadric error at the final resolution.
  const double target_len2 = mean_len2 * double(nv) / opt.target_vertices;
  const double wlen = opt.length_weight * target_len2;

  std::vector<int> version(nv, 0);
  struct Cand {
    double cost;
    int u, v, vu, vv;
    bool operator<(const Cand& o) const { return cost > o.cost; }  // min-heap
  };
  std::priority_queue<Cand> heap;

  auto neighbors = [&](int u) {
    std::vector<int> nb;
    for (int f : vfaces[u]) {
      if (!face_alive[f]) continue;
      for (int k = 0; k < 3; ++k)
        if (tri[f][k] != u) nb.push_back(tri[f][k]);
    }
    std::sort(nb.begin(), nb.end());
    nb.erase(std::unique(nb.begin(), nb.end()), nb.end());
    return nb;
  };
  auto qerr = [](const Eigen::Matrix4d& q, const Vec3& x) {
    Eigen::Vector4d h(x.x(), x.y(), x.z(), 1.0);
    return std::max(0.0, h.dot(q * h));
  };
  // Best of the endpoints and the midpoint (robust, and never leaves the hull
  // of the edge, which keeps thin parts from folding).
  auto best_target = [&](int u, int v, Vec3* x) {
    const Eigen::Matrix4d q = Q[u] + Q[v];
    const Vec3 c[3] = {pos[u], pos[v], 0.5 * (pos[u] + pos[v])};
    double best = 1e300;
    for (const auto& cand : c) {
      const double e = qerr(q, cand);
      if (e < best) {
        best = e;
        *x = cand;
      }
    }
    return best;
  };
  auto push_edge = [&](int u, int v) {
    Vec3 x;
    const double cost = best_target(u, v, &x) + wlen * (pos[u] - pos[v]).squaredNorm();
    heap.push({cost, u, v, version[u], version[v]});
  };
  for (int u = 0; u < nv; ++u)
    for (int v : neighbors(u))
      if (u < v) push_edge(u, v);

  int alive = nv;
  // Refused collapses leave the heap; when it runs dry before the target,
  // refill it from the current edges (their neighbourhoods have changed).
  int refills = 0;
  auto refill = [&]() {
    for (int u = 0; u < nv; ++u)
      if (vert_alive[u])
        for (int v : neighbors(u))
          if (u < v) push_edge(u, v);
  };
  while (alive > opt.target_vertices) {
    if (heap.empty()) {
      if (++refills > 4) break;
      refill();
      if (heap.empty()) break;
    }
    const Cand c = heap.top();
    heap.pop();
    const int u = c.u, v = c.v;
    if (!vert_alive[u] || !vert_alive[v] || version[u] != c.vu || version[v] != c.vv) continue;
    // Link condition: common neighbours are exactly the two apexes of the
    // faces on edge uv.
    const auto nu = neighbors(u), nvb = neighbors(v);
    std::vector<int> common;
    std::set_intersection(nu.begin(), nu.end(), nvb.begin(), nvb.end(), std::back_inserter(common));
    std::vector<int> shared_faces;
    for (int f : vfaces[u]) {
      if (!face_alive[f]) continue;
      const auto& t = tri[f];
      if (t[0] == v || t[1] == v || t[2] == v) shared_faces.push_back(f);
    }
    if (shared_faces.size() != 2 || common.size() != 2) continue;
    if (nu.size() <= 3 || nvb.size() <= 3) continue;  // would create a valence < 3 vertex
    Vec3 x;
    best_target(u, v, &x);
    // Geometry checks on every surviving face around u or v.
    bool ok = true;
    double worst_old = 1.0;
    std::vector<double> new_q;
    for (int w : {u, v}) {
      for (int f : vfaces[w]) {
        if (!face_alive[f]) continue;
        const auto& t = tri[f];
        const bool has_u = t[0] == u || t[1] == u || t[2] == u;
        const bool has_v = t[0] == v || t[1] == v || t[2] == v;
        if (has_u && has_v) continue;
        if (w == v && has_u) continue;  // visited from u
        Vec3 p[3], q[3];
        for (int k = 0; k < 3; ++k) {
          p[k] = pos[t[k]];
          q[k] = (t[k] == u || t[k] == v) ? x : p[k];
        }
        const Vec3 n0 = (p[1] - p[0]).cross(p[2] - p[0]);
        const Vec3 n1 = (q[1] - q[0]).cross(q[2] - q[0]);
        if (n1.norm() < 1e-14) {
          ok = false;
          break;
        }
        if (n0.norm() > 1e-14 && n0.dot(n1) < 0.2 * n0.norm() * n1.norm()) {
          ok = false;
          break;
        }
        worst_old = std::min(worst_old, tri_quality(p[0], p[1], p[2]));
        new_q.push_back(tri_quality(q[0], q[1], q[2]));
      }
      if (!ok) break;
    }
    if (!ok) continue;
    for (double qn : new_q)
      if (qn < opt.min_quality && qn < worst_old) ok = false;
    if (!ok) continue;

    // Collapse v into u.
    pos[u] = x;
    Q[u] += Q[v];
    for (int f : shared_faces) face_alive[f] = 0;
    for (int f : vfaces[v]) {
      if (!face_alive[f]) continue;
      for (int k = 0; k < 3; ++k)
        if (tri[f][k] == v) tri[f][k] = u;
      vfaces[u].push_back(f);
    }
    vfaces[v].clear();
    vert_alive[v] = 0;
    --alive;
    // Drop dead faces from u's list, then refresh the costs around u.
    auto& fu = vfaces[u];
    fu.erase(std::remove_if(fu.begin(), fu.end(), [&](int f) { return !face_alive[f]; }), fu.end());
    std::sort(fu.begin(), fu.end());
    fu.erase(std::unique(fu.begin(), fu.end()), fu.end());
    // Entries of edges not touching u stay valid (their quadrics and ends did
    // not change); their geometric checks are redone when popped.
    ++version[u];
    for (int w : neighbors(u)) push_edge(u, w);
  }

  std::vector<std::array<int, 3>> kept;
  for (int f = 0; f < nf; ++f)
    if (face_alive[f]) kept.push_back(tri[f]);
  return largest_component(pos, kept);
}

std::vector<std::vector<int>> vertex_neighbors(const Eigen::MatrixXi& faces, int num_vertices) {
  std::vector<std::vector<int>> nb(num_vertices);
  for (int f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = faces(f, k), b = faces(f, (k + 1) % 3);
      nb[a].push_back(b);
      nb[b].push_back(a);
    }
  for (auto& n : nb) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  return nb;
}

void taubin_smooth(TriMesh& mesh, int iterations, double lambda, double mu) {
  const auto nb = vertex_neighbors(mesh.faces, mesh.num_vertices());
  Eigen::MatrixXd lap(mesh.vertices.rows(), 3);
  for (int it = 0; it < iterations; ++it) {
    for (double step : {lambda, mu}) {
      for (int i = 0; i < mesh.num_vertices(); ++i) {
        Eigen::RowVector3d m = Eigen::RowVector3d::Zero();
        for (int j : nb[i]) m += mesh.vertices.row(j);
        lap.row(i) = nb[i].empty()
                         ? Eigen::RowVector3d::Zero()
                         : Eigen::RowVector3d(m / double(nb[i].size()) - mesh.vertices.row(i));
      }
      mesh.vertices += step * lap;
    }
  }
}

int improve_by_flips(TriMesh& mesh, int max_passes, double max_dihedral_deg) {
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  auto P = [&](int i) -> Vec3 { return mesh.vertices.row(i).transpose(); };
  auto min_angle = [&](int a, int b, int c) {
    const Vec3 p[3] = {P(a), P(b), P(c)};
    double m = M_PI;
    for (int k = 0; k < 3; ++k) {
      const Vec3 e1 = p[(k + 1) % 3] - p[k], e2 = p[(k + 2) % 3] - p[k];
      const double d = e1.norm() * e2.norm();
      if (d <= 0) return 0.0;
      m = std::min(m, std::acos(std::clamp(e1.dot(e2) / d, -1.0, 1.0)));
    }
    return m;
  };
  auto normal = [&](int a, int b, int c) { return Vec3((P(b) - P(a)).cross(P(c) - P(a))); };
  const double cos_max = std::cos(max_dihedral_deg * M_PI / 180);
  std::vector<int> valence(nv, 0);
  {
    const auto nb = vertex_neighbors(mesh.faces, nv);
    for (int i = 0; i < nv; ++i) valence[i] = static_cast<int>(nb[i].size());
  }
  int total = 0;
  for (int pass = 0; pass < max_passes; ++pass) {
    std::unordered_map<int64_t, int> edge_face;  // directed edge a->b -> face
    std::unordered_map<int64_t, char> undirected;
    auto key = [nv](int a, int b) { return int64_t(a) * nv + b; };
    for (int f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k) {
        const int a = mesh.faces(f, k), b = mesh.faces(f, (k + 1) % 3);
        edge_face[key(a, b)] = f;
        undirected[key(std::min(a, b), std::max(a, b))] = 1;
      }
    std::vector<char> touched(nf, 0);
    int flips = 0;
    for (int f0 = 0; f0 < nf; ++f0) {
      if (touched[f0]) continue;
      for (int k = 0; k < 3; ++k) {
        const int a = mesh.faces(f0, k), b = mesh.faces(f0, (k + 1) % 3),
                  c = mesh.faces(f0, (k + 2) % 3);
        auto it = edge_face.find(key(b, a));
        if (it == edge_face.end()) continue;
        const int f1 = it->second;
        if (touched[f1]) continue;
        int d = -1;
        for (int q = 0; q < 3; ++q)
          if (mesh.faces(f1, q) != a && mesh.faces(f1, q) != b) d = mesh.faces(f1, q);
        if (d < 0 || d == c || valence[a] <= 4 || valence[b] <= 4) continue;
        if (undirected.count(key(std::min(c, d), std::max(c, d)))) continue;
        const Vec3 n0 = normal(a, b, c), n1 = normal(b, a, d);
        if (n0.norm() == 0 || n1.norm() == 0 || n0.normalized().dot(n1.normalized()) < cos_max)
          continue;
        const Vec3 m0 = normal(a, d, c), m1 = normal(b, c, d);
        const Vec3 navg = (n0.normalized() + n1.normalized()).normalized();
        if (m0.dot(navg) <= 0 || m1.dot(navg) <= 0) continue;
        const double before = std::min(min_angle(a, b, c), min_angle(b, a, d));
        const double after = std::min(min_angle(a, d, c), min_angle(b, c, d));
        if (after <= before + 1e-3) continue;
        mesh.faces.row(f0) << a, d, c;
        mesh.faces.row(f1) << b, c, d;
        valence[a]--, valence[b]--, valence[c]++, valence[d]++;
        undirected[key(std::min(c, d), std::max(c, d))] = 1;
        touched[f0] = touched[f1] = 1;
        ++flips;
        break;
      }
    }
    total += flips;
    if (flips == 0) break;
  }
  return total;
}

void relax_onto_surface(TriMesh& mesh, const ScalarField& field, const VectorField& gradient,
                        int iterations, double step) {
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  const auto nb = vertex_neighbors(mesh.faces, nv);
  auto face_normals = [&](const Eigen::MatrixXd& V) {
    Eigen::MatrixXd N(nf, 3);
    for (int f = 0; f < nf; ++f) {
      const Vec3 a = V.row(mesh.faces(f, 0)), b = V.row(mesh.faces(f, 1)),
                 c = V.row(mesh.faces(f, 2));
      N.row(f) = (b - a).cross(c - a).transpose();
    }
    return N;
  };
  for (int it = 0; it < iterations; ++it) {
    const Eigen::MatrixXd old = mesh.vertices;
    const Eigen::MatrixXd N0 = face_normals(old);
    Eigen::MatrixXd vn = Eigen::MatrixXd::Zero(nv, 3);
    for (int f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k) vn.row(mesh.faces(f, k)) += N0.row(f);
    for (int i = 0; i < nv; ++i) {
      if (nb[i].empty()) continue;
      Vec3 m = Vec3::Zero();
      for (int j : nb[i]) m += old.row(j).transpose();
      m /= double(nb[i].size());
      Vec3 n = vn.row(i).transpose();
      const double nn = n.norm();
      Vec3 d = m - Vec3(old.row(i).transpose());
      if (nn > 0) d -= d.dot(n / nn) * (n / nn);
      Vec3 p = Vec3(old.row(i).transpose()) + step * d;
      for (int newton = 0; newton < 3; ++newton) {
        const double f = field(p);
        const Vec3 g = gradient(p);
        const double g2 = g.squaredNorm();
        if (g2 < 1e-12) break;
        p -= (f / g2) * g;
        if (std::abs(f) < 1e-6) break;
      }
      mesh.vertices.row(i) = p.transpose();
    }
    const Eigen::MatrixXd N1 = face_normals(mesh.vertices);
    for (int f = 0; f < nf; ++f) {
      const double a0 = N0.row(f).norm(), a1 = N1.row(f).norm();
      if (N0.row(f).dot(N1.row(f)) < 0.3 * a0 * a1 || a1 < 0.2 * a0)
        for (int k = 0; k < 3; ++k) mesh.vertices.row(mesh.faces(f, k)) = old.row(mesh.faces(f, k));
    }
  }
}

double signed_volume(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  double vol = 0;
  for (int f = 0; f < F.rows(); ++f) {
    const Vec3 a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    vol += a.dot(b.cross(c));
  }
  return vol / 6.0;
}

double winding_number(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                      const Eigen::Vector3d& p) {
  // Van Oosterom & Strackee solid angle per triangle.
  double total = 0;
  for (int f = 0; f < F.rows(); ++f) {
    const Vec3 a = V.row(F(f, 0)).transpose() - p, b = V.row(F(f, 1)).transpose() - p,
               c = V.row(F(f, 2)).transpose() - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double num = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    total += 2.0 * std::atan2(num, den);
  }
  return total / (4.0 * M_PI);
}

MeshReport check_mesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  MeshReport r;
  const int nv = static_cast<int>(V.rows()), nf = static_cast<int>(F.rows());
  std::unordered_map<int64_t, int> undirected, directed;
  auto key = [nv](int a, int b) { return int64_t(a) * nv + b; };
  std::vector<char> used(nv, 0);
  UnionFind uf(nv);
  r.min_area = 1e300;
  r.min_angle_deg = 180;
  for (int f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      assert(a >= 0 && a < nv && b >= 0 && b < nv);
      used[a] = 1;
      uf.unite(a, b);
      undirected[key(std::min(a, b), std::max(a, b))]++;
      directed[key(a, b)]++;
    }
    const Vec3 p0 = V.row(F(f, 0)), p1 = V.row(F(f, 1)), p2 = V.row(F(f, 2));
    r.min_area = std::min(r.min_area, 0.5 * (p1 - p0).cross(p2 - p0).norm());
    const Vec3 p[3] = {p0, p1, p2};
    for (int k = 0; k < 3; ++k) {
      const Vec3 e1 = p[(k + 1) % 3] - p[k], e2 = p[(k + 2) % 3] - p[k];
      const double c = e1.dot(e2) / std::max(e1.norm() * e2.norm(), 1e-300);
      r.min_angle_deg = std::min(r.min_angle_deg, std::acos(std::clamp(c, -1.0, 1.0)) * 180 / M_PI);
    }
  }
  r.edge_manifold = !undirected.empty();
  for (const auto& [k, c] : undirected)
    if (c != 2) r.edge_manifold = false;
  r.consistently_oriented = r.edge_manifold;
  for (const auto& [k, c] : directed) {
    const int a = static_cast<int>(k / nv), b = static_cast<int>(k % nv);
    if (c != 1 || directed.count(key(b, a)) == 0) r.consistently_oriented = false;
  }
  std::vector<char> root(nv, 0);
  for (int i = 0; i < nv; ++i) {
    if (!used[i]) {
      r.unused_vertices++;
      continue;
    }
    const int rt = uf.find(i);
    if (!root[rt]) {
      root[rt] = 1;
      r.components++;
    }
  }
  r.euler_characteristic = nv - static_cast<int>(undirected.size()) + nf;
  r.volume = signed_volume(V, F);
  return r;
}

}  // namespace mshape::body
