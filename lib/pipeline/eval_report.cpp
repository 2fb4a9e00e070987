#include "pipeline/eval_report.h"

#include <spdlog/fmt/fmt.h>
#include "core/torch_api.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/fs.h"
#include "pipeline/paper_figures.h"

namespace mshape::pipeline {

std::string mm(double x) { return std::isfinite(x) ? fmt::format("{:.1f}", x) : "–"; }
std::string pct(double x) { return fmt::format("{:.1f} %", 100.0 * x); }
std::string f3(double x) { return fmt::format("{:.3f}", x); }
nlohmann::json num_or_null(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json();
}

double mean_of(const std::vector<double>& v) {
  if (v.empty()) return std::nan("");
  double s = 0;
  for (double x : v) s += x;
  return s / double(v.size());
}

double median_of(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  const size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  const double hi = v[h];
  if (v.size() % 2) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + h));
}

double std_of(const std::vector<double>& v) {
  if (v.size() < 2) return 0.0;
  const double m = mean_of(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / double(v.size() - 1));
}

std::vector<double> to_doubles(const at::Tensor& t) {
  const auto c = t.to(torch::kFloat64).contiguous().reshape(-1);
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
}

namespace {
std::string md_line(const std::vector<std::string>& cells) {
  std::string s = "|";
  for (const auto& c : cells) s += " " + c + " |";
  return s + "\n";
}
std::string csv_line(const std::vector<std::string>& cells) {
  std::string s;
  for (size_t i = 0; i < cells.size(); ++i) s += (i ? "," : "") + cells[i];
  return s + "\n";
}
}  // namespace

MarkdownTable::MarkdownTable(std::vector<std::string> header) : columns_(header.size()) {
  MSHAPE_CHECK(columns_ >= 1, "MarkdownTable: no columns");
  text_ = md_line(header) + "|";
  for (size_t i = 0; i < columns_; ++i) text_ += "---|";
  text_ += "\n";
}

void MarkdownTable::row(const std::vector<std::string>& cells) {
  MSHAPE_CHECK(cells.size() == columns_, "MarkdownTable: ", cells.size(), " cells for ", columns_,
               " columns");
  text_ += md_line(cells);
}

CsvTable::CsvTable(std::vector<std::string> header)
    : columns_(header.size()), text_(csv_line(header)) {
  MSHAPE_CHECK(columns_ >= 1, "CsvTable: no columns");
}

void CsvTable::row(const std::vector<std::string>& cells) {
  MSHAPE_CHECK(cells.size() == columns_, "CsvTable: ", cells.size(), " cells for ", columns_,
               " columns");
  text_ += csv_line(cells);
}

io::PlotSeries sorted_series(const std::string& label, std::vector<double> errors) {
  std::sort(errors.begin(), errors.end());
  io::PlotSeries s;
  s.label = label;
  for (size_t i = 0; i < errors.size(); ++i) {
    s.x.push_back(errors.size() > 1 ? double(i) / double(errors.size() - 1) : 0.0);
    s.y.push_back(errors[i]);
  }
  return s;
}

EvalReport::EvalReport(std::string out_dir) : out_(std::move(out_dir)) {}

void EvalReport::write_csv(const std::string& name, const CsvTable& table) const {
  write_file_atomic(out_ + "/" + name, table.str());
}

void EvalReport::sorted_errors_plot(
    const std::string& name, const std::string& title, const std::string& y_label,
    const std::vector<std::pair<std::string, std::vector<double>>>& curves) const {
  std::vector<io::PlotSeries> series;
  for (const auto& [label, errors] : curves) series.push_back(sorted_series(label, errors));
  io::PlotOptions po;
  po.title = title;
  po.x_label = "fraction of samples";
  po.y_label = y_label;
  line_plot(name, series, po);
}

void EvalReport::line_plot(const std::string& name, const std::vector<io::PlotSeries>& series,
                           const io::PlotOptions& options) const {
  io::save_line_plot(out_ + "/" + name, series, options);
}

void EvalReport::save(const nlohmann::json& results) const {
  io::save_json_file(out_ + "/results.json", results);
  write_file_atomic(out_ + "/results.md", md_);
}

nlohmann::json paper_figures_json(const std::string& benchmark) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& f : published_figures()) {
    if (benchmark != f.benchmark) continue;
    if (*f.column)
      j[f.key][f.column] = f.mm;
    else
      j[f.key] = f.mm;
  }
  return j;
}

}  // namespace mshape::pipeline
