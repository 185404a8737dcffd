// The line "predicted error: ..." of hopper sim's summary: what the speed-against-error study of
// the nearest scene (docs/speed-vs-error.md) says about the settings of this run, or that none
// applies. Studies: every speed_error.json-style file (kind "hopper speed-error study") in the
// directory (or the one file) named by $HOPPER_SPEED_STUDIES, else in the source tree's
// data_samples/speed_error/.
//
//   std::printf("predicted error: %s\n", hopper::apps::PredictedErrorNote(scene).c_str());
#pragma once

#include <string>

#include "sim/scene/scene.hpp"

namespace hopper::apps {

std::string PredictedErrorNote(const sim::Scene& scene);

}  // namespace hopper::apps
