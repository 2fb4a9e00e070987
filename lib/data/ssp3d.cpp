#include "data/ssp3d.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <map>

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include "core/error.h"
#include "core/random.h"
#include "data/npz_check.h"
#include "io/npy.h"

namespace mshape::data {
namespace {

std::string where_from(const std::string& root) {
  return str_cat("SSP-3D comes from ", kSsp3dUrl, " (unzip it) and must be placed at --data-root (",
                 root, ")");
}

char parse_gender(const std::string& g, const std::string& file, int64_t i) {
  std::string s;
  for (char c : g) s += char(std::tolower(static_cast<unsigned char>(c)));
  if (s == "m" || s == "male") return 'm';
  if (s == "f" || s == "female") return 'f';
  fail(file, ": key 'genders': row ", i, ": expected 'm' or 'f', got '", g, "'");
}

}  // namespace

void Ssp3dOptions::check() const {
  MSHAPE_CHECK(!root.empty(), "ssp3d: root: the SSP-3D folder must be given (", kSsp3dUrl, ")");
}

std::string Ssp3dDataset::image_path(int64_t i) const {
  return detail::join_path(detail::join_path(root, "images"), fnames.at(size_t(i)));
}

std::string Ssp3dDataset::silhouette_path(int64_t i) const {
  return detail::join_path(detail::join_path(root, "silhouettes"), fnames.at(size_t(i)));
}

Ssp3dDataset load_ssp3d(const Ssp3dOptions& options) {
  options.check();
  const std::string& root = options.root;
  MSHAPE_CHECK(detail::dir_exists(root), root, ": SSP-3D folder not found; ", where_from(root));
  const std::string file = detail::join_path(root, "labels.npz");
  MSHAPE_CHECK(detail::file_exists(file), file, ": not found; ", where_from(root));
  const io::Npz npz = io::load_npz(file);

  Ssp3dDataset d;
  d.root = root;
  d.fnames = detail::string_key(npz, "fnames", file, -1, "");
  const int64_t n = d.size();
  MSHAPE_CHECK(n > 0, file, ": key 'fnames': no samples");
  for (int64_t i = 0; i < n; ++i) {
    const std::string& f = d.fnames[size_t(i)];
    MSHAPE_CHECK(!f.empty() && f.find("..") == std::string::npos && f[0] != '/', file,
                 ": key 'fnames': row ", i, ": invalid file name '", f, "'");
  }
  d.shapes = detail::numeric_key(npz, "shapes", file, {-2, 10}, n, "fnames");
  d.poses = detail::numeric_key(npz, "poses", file, {-2, 72}, n, "fnames");
  d.cam_trans = detail::numeric_key(npz, "cam_trans", file, {-2, 3}, n, "fnames");
  d.joints2d = detail::numeric_key(npz, "joints2D", file, {-2, kNumCoco, 3}, n, "fnames");
  d.bbox_centres = detail::numeric_key(npz, "bbox_centres", file, {-2, 2}, n, "fnames");
  d.bbox_whs = detail::numeric_key(npz, "bbox_whs", file, {-2}, n, "fnames");
  MSHAPE_CHECK((d.bbox_whs > 0).all().item<bool>(), file,
               ": key 'bbox_whs': every box side must be > 0");
  const std::vector<std::string> g = detail::string_key(npz, "genders", file, n, "fnames");
  d.genders.resize(size_t(n));
  for (int64_t i = 0; i < n; ++i) d.genders[size_t(i)] = parse_gender(g[size_t(i)], file, i);

  if (options.check_files) {
    for (const char* sub : {"images", "silhouettes"}) {
      const std::string dir = detail::join_path(root, sub);
      MSHAPE_CHECK(detail::dir_exists(dir), dir, ": folder not found; ", where_from(root));
    }
    for (int64_t i = 0; i < n; ++i) {
      for (const std::string& p : {d.image_path(i), d.silhouette_path(i)}) {
        MSHAPE_CHECK(detail::file_exists(p), p, ": not found (listed in ", file,
                     " key 'fnames' row ", i, "); ", where_from(root));
      }
    }
  }

  d.subject = options.grouping == Ssp3dGrouping::kShapes ? subjects_from_shapes(d.shapes)
                                                        : subjects_from_fname_prefix(d.fnames);
  d.num_subjects =
      d.subject.empty() ? 0 : *std::max_element(d.subject.begin(), d.subject.end()) + 1;
  spdlog::info("ssp3d: {} images of {} subjects from {} (grouping by {})", n, d.num_subjects, root,
               enum_name(options.grouping));
  return d;
}

std::vector<int> subjects_from_shapes(const at::Tensor& shapes) {
  MSHAPE_CHECK(shapes.defined() && shapes.dim() == 2, "subjects_from_shapes: shapes must be [N,K]");
  const at::Tensor s = shapes.to(torch::kFloat64).contiguous().cpu();
  const int64_t n = s.size(0), k = s.size(1);
  const double* p = s.data_ptr<double>();
  std::map<std::vector<double>, int> ids;
  std::vector<int> out(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    std::vector<double> row(p + i * k, p + (i + 1) * k);
    for (double& v : row) v = v == 0.0 ? 0.0 : v;  // -0 == +0
    auto it = ids.emplace(std::move(row), int(ids.size())).first;
    out[size_t(i)] = it->second;
  }
  return out;
}

std::vector<int> subjects_from_fname_prefix(const std::vector<std::string>& fnames) {
  std::map<std::string, int> ids;
  std::vector<int> out;
  out.reserve(fnames.size());
  for (const std::string& f : fnames) {
    std::string stem =
        f.substr(f.find_last_of('/') == std::string::npos ? 0 : f.find_last_of('/') + 1);
    const size_t dot = stem.find_last_of('.');
    if (dot != std::string::npos && dot > 0) stem = stem.substr(0, dot);
    size_t end = stem.size();
    while (end > 0 && std::isdigit(static_cast<unsigned char>(stem[end - 1]))) --end;
    if (end < stem.size() && end > 0 && (stem[end - 1] == '_' || stem[end - 1] == '-'))
      stem = stem.substr(0, end - 1);
    auto it = ids.emplace(stem, int(ids.size())).first;
    out.push_back(it->second);
  }
  return out;
}

std::vector<EvalGroup> make_eval_groups(const std::vector<int>& subject_of, int max_group_size,
                                        uint64_t seed) {
  MSHAPE_CHECK(max_group_size >= 1, "make_eval_groups: max_group_size must be >= 1, got ",
               max_group_size);
  std::map<int, std::vector<int64_t>> by_subject;
  for (size_t i = 0; i < subject_of.size(); ++i) {
    MSHAPE_CHECK(subject_of[i] >= 0, "make_eval_groups: subject id of row ", i, " is negative");
    by_subject[subject_of[i]].push_back(int64_t(i));
  }
  const uint64_t stream = stream_id("eval_groups");
  std::vector<EvalGroup> groups;
  for (auto& [subject, rows] : by_subject) {
    // Shuffle first so that consecutive frames (similar poses and
    // orientations) are not always grouped together (supplementary,
    // "SSP-3D Evaluation Groups").
    // Fisher-Yates with Rng::randint rather than std::shuffle, whose
    // algorithm differs between standard libraries: the groups are then the
    // same on every platform for a seed.
    Rng rng(seed, stream, uint64_t(subject));
    for (size_t i = rows.size(); i > 1; --i) {
      const size_t j = size_t(rng.randint(0, int64_t(i)));
      std::swap(rows[i - 1], rows[j]);
    }
    for (size_t start = 0; start < rows.size(); start += size_t(max_group_size)) {
      EvalGroup g;
      g.subject = subject;
      const size_t end = std::min(rows.size(), start + size_t(max_group_size));
      g.indices.assign(rows.begin() + long(start), rows.begin() + long(end));
      groups.push_back(std::move(g));
    }
  }
  return groups;
}

}  // namespace mshape::data
