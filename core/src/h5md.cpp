// The unit check of the H5MD readers (layout in core/h5md.hpp).
#include "core/h5md.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>

#include "core/error.hpp"
#include "core/h5.hpp"

namespace hopper::h5md {

void CheckUnit(hid_t file, const std::string& path, const std::string& dataset, const std::vector<std::string>& accepted) {
  const std::string expected = fmt::format("\"{}\"", fmt::join(accepted, "\" or \""));
  if (!H5HasAttribute(file, dataset, "unit"))
    throw InputError(fmt::format("{}: dataset {} has no \"unit\" attribute; expected {} (SI)", path, dataset, expected));
  const std::string unit = H5GetStringAttribute(file, dataset, "unit");
  if (std::find(accepted.begin(), accepted.end(), unit) == accepted.end())
    throw InputError(fmt::format("{}: dataset {} has unit = \"{}\"; expected {} (SI)", path, dataset, unit, expected));
}

}  // namespace hopper::h5md
