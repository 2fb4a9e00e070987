#pragma once
// Reading back the evaluation's CSV files in tests: rows of cells, and the
// mean of one column over the rows that match a filter.

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

namespace mshape::pipeline::test {

// Every line of `path` split at commas (header first).
inline std::vector<std::vector<std::string>> read_csv(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cells.push_back(c);
    rows.push_back(cells);
  }
  return rows;
}

// The index of `name` in the header row (REQUIREs it).
inline size_t csv_column(const std::vector<std::vector<std::string>>& rows,
                         const std::string& name) {
  REQUIRE(!rows.empty());
  for (size_t c = 0; c < rows[0].size(); ++c)
    if (rows[0][c] == name) return c;
  FAIL("no column " << name);
  return 0;
}

// Mean of column `name` over the rows whose cells in the `where` columns
// equal the given values ({column, value} pairs); 0 rows: NaN.
inline double csv_mean(const std::string& path, const std::string& name,
                       const std::vector<std::pair<std::string, std::string>>& where = {}) {
  const auto rows = read_csv(path);
  const size_t col = csv_column(rows, name);
  std::vector<size_t> wcols;
  for (const auto& w : where) wcols.push_back(csv_column(rows, w.first));
  double s = 0;
  int n = 0;
  for (size_t r = 1; r < rows.size(); ++r) {
    bool ok = true;
    for (size_t k = 0; k < where.size(); ++k) ok = ok && rows[r][wcols[k]] == where[k].second;
    if (!ok) continue;
    s += std::stod(rows[r][col]);
    ++n;
  }
  return n ? s / n : std::nan("");
}

}  // namespace mshape::pipeline::test
