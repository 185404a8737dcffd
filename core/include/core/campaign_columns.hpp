// The columns of a campaign table, one row per configuration (D, W_B, W, d) with the mean flow
// rate of its repeats (docs/formats.md, "campaign.csv / campaign.h5"), defined here once for both
// writers: the lab's (exp/loadcell, `hopper rate`) and the sweep's (sweep/, `hopper sweep`, after
// its varied-key columns), so that hopper fit, calibrate and report read one table whoever wrote it.
//
//   D_mm W_B_mm W_mm d_mm                  mm    outlet, baffle length, width, grain diameter
//   n_repeats n_used                       1     runs of the configuration; runs in the mean
//   Q_grains_per_s Q_se_grains_per_s
//   Q_sd_grains_per_s                      1/s   mean, its standard error, the repeats' sd
//   Q_ci95_low_grains_per_s
//   Q_ci95_high_grains_per_s               1/s   the 95 % t interval of the mean
//   Q_g_per_s Q_se_g_per_s                 g/s   the same in mass
//   flags                                  —     ';'-separated words
// In campaign.h5 each column is the dataset /campaign/<name> with the unit attribute given here.
//
//   hopper::CsvTable t;
//   t.columns = hopper::CampaignColumnNames();            // D_mm, W_B_mm, ..., flags
//   hopper::CampaignRow r;  r.outlet_mm = 18; ...
//   t.rows.push_back(hopper::CampaignCells(r, hopper::MissingCell::kEmpty));
//   hopper::WriteCampaignColumnsH5(h5.id(), rows);           // campaign.h5: /campaign/<name>
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/h5.hpp"
#include "core/output.hpp"

namespace hopper {

// The values of one row, in the table's units.
struct CampaignRow {
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  double outlet_mm = kNaN, baffle_mm = kNaN, width_mm = kNaN, diameter_mm = kNaN;
  std::int64_t n_repeats = 0, n_used = 0;
  double q_grains_s = kNaN, q_se_grains_s = kNaN, q_sd_grains_s = kNaN;
  double q_ci95_low_grains_s = kNaN, q_ci95_high_grains_s = kNaN;
  double q_g_s = kNaN, q_se_g_s = kNaN;
  std::vector<std::string> flags;
};

struct CampaignColumn {
  const char* name;
  const char* unit;                   // the HDF5 unit attribute ("" for the text column flags)
  double CampaignRow::*number;        // the value of a number column (null: n_repeats, n_used, flags)
  std::int64_t CampaignRow::*count;   // the value of an integer column (null otherwise)
};

inline constexpr CampaignColumn kCampaignColumns[] = {
    {"D_mm", "mm", &CampaignRow::outlet_mm, nullptr},
    {"W_B_mm", "mm", &CampaignRow::baffle_mm, nullptr},
    {"W_mm", "mm", &CampaignRow::width_mm, nullptr},
    {"d_mm", "mm", &CampaignRow::diameter_mm, nullptr},
    {"n_repeats", "1", nullptr, &CampaignRow::n_repeats},
    {"n_used", "1", nullptr, &CampaignRow::n_used},
    {"Q_grains_per_s", "1/s", &CampaignRow::q_grains_s, nullptr},
    {"Q_se_grains_per_s", "1/s", &CampaignRow::q_se_grains_s, nullptr},
    {"Q_sd_grains_per_s", "1/s", &CampaignRow::q_sd_grains_s, nullptr},
    {"Q_ci95_low_grains_per_s", "1/s", &CampaignRow::q_ci95_low_grains_s, nullptr},
    {"Q_ci95_high_grains_per_s", "1/s", &CampaignRow::q_ci95_high_grains_s, nullptr},
    {"Q_g_per_s", "g/s", &CampaignRow::q_g_s, nullptr},
    {"Q_se_g_per_s", "g/s", &CampaignRow::q_se_g_s, nullptr},
    {"flags", "", nullptr, nullptr},
};

// The names in table order.
inline std::vector<std::string> CampaignColumnNames() {
  std::vector<std::string> names;
  for (const CampaignColumn& c : kCampaignColumns) names.emplace_back(c.name);
  return names;
}

// The flags cell: the words joined by ';'.
inline std::string CampaignFlags(const CampaignRow& r) {
  std::string s;
  for (const std::string& f : r.flags) s += (s.empty() ? "" : ";") + f;
  return s;
}

// How a number that is not finite is written: the sweep leaves the cell empty, the lab writes
// "nan" (both documented: docs/sweeps.md, docs/loadcell.md).
enum class MissingCell { kEmpty, kNan };

// The cells of one row in the order of kCampaignColumns (numbers as CsvNumber).
inline std::vector<std::string> CampaignCells(const CampaignRow& r, MissingCell missing) {
  std::vector<std::string> cells;
  for (const CampaignColumn& c : kCampaignColumns) {
    if (c.number) {
      const double v = r.*c.number;
      cells.push_back(std::isfinite(v) || missing == MissingCell::kNan ? CsvNumber(v) : std::string());
    } else if (c.count) {
      cells.push_back(std::to_string(r.*c.count));
    } else {
      cells.push_back(CampaignFlags(r));
    }
  }
  return cells;
}

// The columns as datasets /campaign/<name> of an open HDF5 file: numbers with their unit
// attribute, the counts as integers ("1"), flags as strings (when there are rows).
inline void WriteCampaignColumnsH5(hid_t file, const std::vector<CampaignRow>& rows) {
  H5EnsureGroup(file, "/campaign");
  const hsize_t n = rows.size();
  for (const CampaignColumn& c : kCampaignColumns) {
    const std::string path = std::string("/campaign/") + c.name;
    if (c.number) {
      std::vector<double> v;
      for (const CampaignRow& r : rows) v.push_back(r.*c.number);
      H5WriteDoubles(file, path, v, {n}, c.unit);
    } else if (c.count) {
      std::vector<std::int64_t> v;
      for (const CampaignRow& r : rows) v.push_back(r.*c.count);
      H5WriteInts(file, path, v, {n}, c.unit);
    } else if (n > 0) {
      std::vector<std::string> v;
      for (const CampaignRow& r : rows) v.push_back(CampaignFlags(r));
      H5WriteStrings(file, path, v);
    }
  }
}

}  // namespace hopper
