#pragma once
// The one writer of evaluation reports (pipeline/evaluate.h "Outputs"),
// shared by every benchmark's evaluator: markdown tables, CSV files, line
// plots (sorted per-sample errors, reliability diagrams) and results.json +
// results.md, all written atomically into one folder; plus the number
// formats the reports use, so every table prints a figure the same way.
//
//   EvalReport rep(out_dir);
//   MarkdownTable t({"Input", "MPJPE-SC (mm)"});
//   t.row({"Ours", mm(61.04)});          // "| Ours | 61.0 |"
//   rep.md() += t.str();
//   CsvTable csv({"index", "mpjpe_sc_mm"});
//   csv.row({"0", f3(61.04)});
//   rep.write_csv("per_sample.csv", csv);
//   rep.sorted_errors_plot("sorted_errors.png", "3DPW: ...", "mm", {{"MPJPE-SC", errors}});
//   rep.save(results_json);              // results.json + results.md

#include <string>
#include <utility>
#include <vector>

#include <ATen/core/Tensor.h>

#include "io/json_file.h"
#include "io/plot.h"

namespace mshape::pipeline {

// "14.4" (one decimal) or "–" for a non-finite figure (mm, degrees).
std::string mm(double x);
// "68.3 %" for 0.683.
std::string pct(double x);
// "{:.3f}" (CSV columns; "nan" for NaN, as CSV readers expect).
std::string f3(double x);
// A JSON number, or null for a non-finite one (NaN is not JSON).
nlohmann::json num_or_null(double x);

// Mean and median (mean of the two middle values for an even count), NaN
// when empty; sample standard deviation (n − 1), 0 for fewer than two values.
double mean_of(const std::vector<double>& v);
double median_of(std::vector<double> v);
double std_of(const std::vector<double>& v);
// Any tensor as float64 values in row-major order.
std::vector<double> to_doubles(const at::Tensor& t);

// A markdown table: "| a | b |" rows under a header and its "|---|---|" rule.
class MarkdownTable {
 public:
  explicit MarkdownTable(std::vector<std::string> header);
  // Cells as they are printed; as many as the header has.
  void row(const std::vector<std::string>& cells);
  std::string str() const { return text_; }

 private:
  size_t columns_;
  std::string text_;
};

// A CSV file: a header line and rows of preformatted cells.
class CsvTable {
 public:
  explicit CsvTable(std::vector<std::string> header);
  void row(const std::vector<std::string>& cells);
  const std::string& str() const { return text_; }

 private:
  size_t columns_;
  std::string text_;
};

// Sorted per-sample error curve (paper Fig. 5): x = rank as a fraction of
// the samples (0..1), y = the errors in ascending order.
io::PlotSeries sorted_series(const std::string& label, std::vector<double> errors);

class EvalReport {
 public:
  // Files go into out_dir (which must exist).
  explicit EvalReport(std::string out_dir);

  // results.md so far; evaluators append to it.
  std::string& md() { return md_; }
  const std::string& markdown() const { return md_; }
  const std::string& out_dir() const { return out_; }

  void write_csv(const std::string& name, const CsvTable& table) const;
  // The sorted per-sample errors of each (label, errors) in one plot.
  void sorted_errors_plot(const std::string& name, const std::string& title,
                          const std::string& y_label,
                          const std::vector<std::pair<std::string, std::vector<double>>>& curves)
      const;
  void line_plot(const std::string& name, const std::vector<io::PlotSeries>& series,
                 const io::PlotOptions& options) const;
  // results.json (results) and results.md (md()).
  void save(const nlohmann::json& results) const;

 private:
  std::string out_;
  std::string md_;
};

// The published figures of one benchmark (pipeline/paper_figures.h) as
// results.json's "paper" block: synthetic {key: {clean, corrupted}}, the
// others {key: mm}.
nlohmann::json paper_figures_json(const std::string& benchmark);

}  // namespace mshape::pipeline
