// Test helper: the rows of a numeric CSV with a one-line header (NaN allowed),
// for checking simulated logs and their truth/ against each other.
#pragma once

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace feeler::testing {

inline std::vector<std::vector<double>> ReadNumericCsv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<double> r;
    std::stringstream ss(line);
    std::string f;
    while (std::getline(ss, f, ','))
      r.push_back(f == "nan" || f == "NaN" ? NAN : std::stod(f));
    rows.push_back(r);
  }
  return rows;
}

}  // namespace feeler::testing
