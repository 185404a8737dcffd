// The feed of tracked beads into the coarse-graining fields (cg/), private to exp/video: the one
// loop behind AddToFields (analyse.hpp, one bead size) and AddPopulationsToFields (populations.hpp,
// each bead its population's size). Every kept point with a finite velocity enters as a grain of
// mass 1 (the velocity field is then the number-weighted mean) and radius radius_m(i) [m].
#pragma once

#include <cstddef>
#include <functional>

#include "cg/coarse_graining.hpp"
#include "exp/video/analyse.hpp"

namespace hopper::video::detail {

// Rows i of `rows` with keep(i) and a finite (vx_m_s, vy_m_s), in row order, added to `fields`.
void AddTrackedBeadsToFields(const TrackRows& rows, const std::function<bool(std::size_t)>& keep,
                             const std::function<double(std::size_t)>& radius_m, cg::TimeAveragedFields* fields);

}  // namespace hopper::video::detail
