// A required number of a JSON object within [lo, hi], the error naming the
// key and the range (JSON has no NaN; 1e308 is a number too).
#pragma once

#include <sstream>
#include <string>

#include "raf/json_file.hpp"

namespace raf {

inline std::string shortest_number(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

inline double bounded_number(const JsonReader& r, const std::string& key, double lo, double hi) {
  const double v = r.number(key);
  if (!(v >= lo && v <= hi))
    r.at(key).fail("must be " + shortest_number(lo) + ".." + shortest_number(hi) + ", got " +
                   shortest_number(v));
  return v;
}

}  // namespace raf
