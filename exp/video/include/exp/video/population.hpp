// Bead populations: several kinds of bead in one back-lit frame (e.g. large opaque beads with
// smaller transparent glass ones), each detected with its own model (exp/video/populations.hpp).
//
// Looks (back-lit, optical density N = -ln(I / B) of locate.hpp, e(rho; R) = 0.5 erfc((rho - R) /
// (sqrt(2) edge_sigma)) the blurred edge of a disc of radius R):
//   opaque: a dark disc, N = -ln(1 - a e(rho; r)), a the absorbed fraction (from the frame);
//   glass:  a transparent sphere acts as a lens: a dark ring around a bright centre,
//           T = 1 - (1 - ring) e(rho; r) + (centre - ring) e(rho; f r), N = -ln T, with ring =
//           ring_transmission, centre = centre_transmission, f = centre_fraction — the same
//           formula as the renderer's lens look (RenderOptions::lens_*, synthetic.hpp).
// The fit scales each bead's profile by its own amplitude A (A P(rho), P normalised to 1 at its
// darkest radius), so the transmissions set the profile's shape, not its depth.
//
//   hopper::video::Population glass;
//   glass.name = "glass";  glass.diameter_px = 8;  glass.look = hopper::video::BeadLook::kGlass;
//   std::string why;
//   if (!glass.Validate(&why)) throw hopper::InputError(why);
#pragma once

#include <string>
#include <string_view>

namespace hopper::video {

enum class BeadLook { kOpaque, kGlass };
// "opaque" / "glass".
bool ParseBeadLook(std::string_view text, BeadLook* look);
const char* ToString(BeadLook look);

struct Population {
  std::string name;
  double diameter_px = 12.0;
  double diameter_m = 0.0;  // physical diameter (fields, packing fraction); 0: unknown
  BeadLook look = BeadLook::kOpaque;
  double min_signal = 0.0;  // matched-filter threshold (units of N); 0: 0.3
  // Glass look (as RenderOptions::lens_ring_transmission, lens_centre_transmission, lens_centre_fraction).
  double ring_transmission = 0.2;
  double centre_transmission = 0.9;
  double centre_fraction = 0.45;
  // "population[1].diameter_px = 2 violates 3 <= diameter_px <= 200" style messages.
  bool Validate(std::string* why) const;
};

}  // namespace hopper::video
