#pragma once
// JSON numbers of the result files (estimate.json, report.json): nlohmann-json, with null where a
// value is not available (a non-finite std, an order not established) — JSON has no NaN or infinity.
#include <nlohmann/json.hpp>

#include <cmath>
#include <vector>

namespace ifsi::io {

using Json = nlohmann::ordered_json;

inline Json Number(double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); }

inline Json NumberList(const std::vector<double> &v)
{
  Json a = Json::array();
  for (double x : v) a.push_back(Number(x));
  return a;
}

} // namespace ifsi::io
