#include "pipeline/paper_figures.h"

#include <cmath>

namespace mshape::pipeline {

const std::vector<PublishedFigure>& published_figures() {
  static const std::vector<PublishedFigure> table = {
      // Synthetic set, PVE-T-SC (paper Table 1).
      {"synthetic", "single/pc", "clean", 14.4, "paper Table 1"},
      {"synthetic", "single/pc", "corrupted", 15.1, "paper Table 1"},
      {"synthetic", "quadruplets/mean", "clean", 13.1, "paper Table 1"},
      {"synthetic", "quadruplets/mean", "corrupted", 13.3, "paper Table 1"},
      {"synthetic", "quadruplets/pc", "clean", 13.0, "paper Table 1"},
      {"synthetic", "quadruplets/pc", "corrupted", 12.8, "paper Table 1"},
      {"synthetic", "pairs_front_left_back_right/pc", "clean", 13.5, "paper Table 1"},
      {"synthetic", "pairs_front_left_back_right/pc", "corrupted", 13.4, "paper Table 1"},
      {"synthetic", "pairs_front_back_left_right/pc", "clean", 13.6, "paper Table 1"},
      {"synthetic", "pairs_front_back_left_right/pc", "corrupted", 13.8, "paper Table 1"},
      // SSP-3D, PVE-T-SC with predicted inputs (paper Tables 2 and 4).
      {"ssp3d", "1/pc", "", 15.2, "paper Table 2"},
      {"ssp3d", "2/pc", "", 13.9, "paper Table 2"},
      {"ssp3d", "3/pc", "", 13.6, "paper Table 2"},
      {"ssp3d", "4/pc", "", 13.5, "paper Table 2"},
      {"ssp3d", "5/pc", "", 13.3, "paper Table 2"},
      {"ssp3d", "5/mean", "", 13.6, "paper Table 4"},
      // SSP-3D with the dataset's silhouettes and joints (supplementary Table 6).
      {"ssp3d", "gt_inputs/pve_t_sc", "", 14.4, "paper supplementary Table 6"},
      {"ssp3d", "gt_inputs/pve_pa", "", 69.9, "paper supplementary Table 6"},
      // The peer method on SSP-3D.
      {"ssp3d", "straps/single", "", 15.9, "STRAPS (paper Table 4)"},
      {"ssp3d", "straps/5/mean", "", 14.4, "STRAPS (paper Table 4)"},
      // 3DPW, 14 LSP joints (paper Table 5, supplementary Table 6).
      {"3dpw", "predicted/mpjpe_sc", "", 90.9, "paper Table 5"},
      {"3dpw", "predicted/mpjpe_pa", "", 61.0, "paper Table 5"},
      {"3dpw", "gt_synthetic/mpjpe_sc", "", 64.3, "paper supplementary Table 6"},
      {"3dpw", "gt_synthetic/mpjpe_pa", "", 45.7, "paper supplementary Table 6"},
  };
  return table;
}

double published_figure(const std::string& benchmark, const std::string& key,
                        const std::string& column) {
  for (const auto& f : published_figures())
    if (benchmark == f.benchmark && key == f.key && column == f.column) return f.mm;
  return std::nan("");
}

}  // namespace mshape::pipeline
