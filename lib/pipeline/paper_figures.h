#pragma once
// The published figures the evaluation reports quote beside ours: the
// paper's (REFERENCE.md "Paper figures") and its peers' (STRAPS), all in one
// table of data (paper_figures.cpp) so a figure is written down once.
//
// Units: millimetres (PVE-T-SC, PVE-PA, MPJPE-SC, MPJPE-PA).
// Keys are those of results.json:
//   synthetic  row key of table1_pve_t_sc_mm ("single/pc", "quadruplets/mean",
//              ...), column "clean" or "corrupted"
//   ssp3d      "<N>/<method>" of table2_pve_t_sc_mm ("1/pc", "5/mean"),
//              "gt_inputs/pve_t_sc", "gt_inputs/pve_pa" (supplementary
//              Table 6), "straps/single", "straps/5/mean" (STRAPS, Table 4)
//   3dpw       "predicted/mpjpe_sc|pa" (Table 5), "gt_synthetic/mpjpe_sc|pa"
//              (supplementary Table 6)

#include <string>
#include <vector>

namespace mshape::pipeline {

struct PublishedFigure {
  const char* benchmark;  // "synthetic", "ssp3d" or "3dpw"
  const char* key;        // see above
  const char* column;     // synthetic: "clean" or "corrupted"; "" elsewhere
  double mm;
  const char* source;     // where it is printed, e.g. "paper Table 1", "STRAPS (paper Table 4)"
};

// Every figure, in the order of the tables they come from.
const std::vector<PublishedFigure>& published_figures();

// The figure of (benchmark, key, column), NaN when the table has none (e.g.
// rows the paper does not report: the mean-shape baseline, pairs with Mean).
double published_figure(const std::string& benchmark, const std::string& key,
                        const std::string& column = "");

}  // namespace mshape::pipeline
