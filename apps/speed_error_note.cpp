// hopper sim's "predicted error" line (speed_error_note.hpp): reads the shipped studies and
// asks sweep::PredictSpeedError of the nearest one (smallest scene distance).
#include "speed_error_note.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "sweep/speed_error.hpp"

#ifndef HOPPER_SPEED_STUDIES_DIR
#define HOPPER_SPEED_STUDIES_DIR ""
#endif

namespace hopper::apps {

std::string PredictedErrorNote(const sim::Scene& scene) {
  namespace fs = std::filesystem;
  const char* env = std::getenv("HOPPER_SPEED_STUDIES");
  const fs::path where = env && *env ? fs::path(env) : fs::path(HOPPER_SPEED_STUDIES_DIR);
  std::vector<fs::path> files;
  std::error_code ec;
  if (fs::is_regular_file(where, ec)) files.push_back(where);
  else if (fs::is_directory(where, ec))
    for (const auto& e : fs::directory_iterator(where, ec))
      if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  sweep::ErrorPrediction best;
  for (const fs::path& f : files) {
    std::ifstream in(f);
    nlohmann::json study = nlohmann::json::parse(in, nullptr, false);
    if (study.is_discarded() || !study.is_object() || study.value("kind", std::string()) != sweep::kSpeedErrorKind) continue;
    study["file"] = f.string();
    const sweep::ErrorPrediction p = sweep::PredictSpeedError(scene, study);
    if (best.text.empty() || p.distance < best.distance) best = p;
  }
  if (best.text.empty()) return fmt::format("none applies (no speed-error study in {})", where.empty() ? "(none given)" : where.string());
  return best.text;
}

}  // namespace hopper::apps
