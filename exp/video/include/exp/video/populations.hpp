// Several bead populations in one back-lit frame (LocateOptions::populations, `[[population]]`
// tables of the track configuration): detection with one model per population, linking within
// each population, and a bidisperse synthetic flow with exact truth.
//
// Detection (LocatePopulations, called by Locate when populations are given), on the optical
// density N of locate.hpp:
//   1. per population p a matched filter: the correlation of N with p's own bead profile
//      (population.hpp: opaque disc or glass lens, normalised to unit sum), local maxima in a
//      window of 0.6 d_p above min_signal;
//   2. candidates of any populations closer than 0.6 (r_i + r_j) are one bead (the same rule as
//      the 0.6 d minimum separation within one population): a conflict group; its provisional
//      member is the one whose profile correlates best with N (normalised correlation);
//   3. all provisional beads are drawn into one model image and fitted (Gauss-Newton on
//      (c_x, c_y, A, b), neighbours modelled, as locate.hpp); then each group with several members
//      is decided by a swap test: every member in turn is fitted in the model of all the other
//      beads and the one leaving the smallest sum of squared residuals over the group's pixels is
//      kept (one bead, one label), twice, with a fit sweep after each;
//   4. the goodness-of-fit cut of locate.hpp per population (max_misfit, misfit_factor times the
//      population's median), in rounds (dark lines, edges and shadows are not beads);
//   5. mask, ROI, margins and partial beads as locate.hpp; Detections::population the index of
//      the population, confidence relative to the population's median signal.
//
//   hopper::video::LocateOptions o;
//   o.populations = {large, glass};  // population.hpp
//   hopper::video::Detections d = hopper::video::Locate(frame, o);   // d.population[i] in {0, 1}
//   hopper::video::PopulationLinker linker(link_options, o.populations.size());
//   hopper::video::Detections linked = linker.Push(d);  // tracks never change population
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <memory>
#include <random>
#include <vector>

#include "cg/coarse_graining.hpp"
#include "exp/video/analyse.hpp"
#include "exp/video/link.hpp"
#include "exp/video/locate.hpp"
#include "exp/video/synthetic.hpp"

namespace hopper::video {

// Step 1 on: `normalised` is N (CV_32F) of the frame. Called by Locate.
Detections LocatePopulations(const cv::Mat& normalised, const LocateOptions& options);

// One Linker per population; global track id = local id * populations + population.
class PopulationLinker {
 public:
  PopulationLinker(const LinkOptions& options, std::size_t populations);
  Detections Push(const Detections& frame);
  LinkStats stats() const;                     // summed over the populations
  const LinkStats& stats(std::size_t population) const { return linkers_.at(population)->stats(); }

 private:
  std::vector<std::unique_ptr<Linker>> linkers_;
};

// The detections of one population (positions and track ids; for the outlet counter).
Detections OfPopulation(const Detections& linked, std::uint8_t population);

// Feeds the track rows of population `only` (-1: every population) to the cg time average, each
// bead as a grain of its population's diameter diameters_m[population] (mass 1; AddToFields of
// analyse.hpp with one diameter per population). One snapshot per call.
void AddPopulationsToFields(const TrackRows& rows, const std::vector<double>& diameters_m, int only, cg::TimeAveragedFields* fields);

// Bidisperse kinematic flow: the chains of KinematicFlow (synthetic.hpp), spaced by the largest
// diameter, each bead of a chain drawn at random from the populations with the given number
// fractions; consecutive beads of a chain are (r_i + r_j)(1 + gap) apart, so no beads overlap.
// Truth per bead: position, velocity and population.
struct MixedFlowOptions {
  KinematicOptions kinematic;              // diameter_px is ignored (the populations' are used)
  std::vector<double> diameters_px;        // one per population
  std::vector<double> fractions;           // number fractions (normalised)
  bool Validate(std::string* why) const;
};

struct MixedTruth {
  TruthFrame beads;
  std::vector<std::uint8_t> population;
  std::vector<double> diameter_px;
};

class MixedFlow {
 public:
  MixedFlow(const MixedFlowOptions& options, std::uint64_t seed);  // InputError if invalid
  MixedTruth At(double t_frame) const;
  // True beads per frame through the line for chains with x in [x0, x1], per population.
  std::vector<double> FlowRatePerFrame(double x0_px, double x1_px) const;
  const MixedFlowOptions& options() const { return options_; }

 private:
  MixedFlowOptions options_;
  double spacing_ = 0.0;
  std::vector<double> x_, speed_, phase_;
  // Per chain a repeating sequence of beads (population, offset along the chain from bead 0).
  struct Chain {
    std::vector<std::uint8_t> population;
    std::vector<double> offset;
    double period = 0.0;
  };
  std::vector<Chain> chains_;
};

// Renders a frame of the mixed flow (glass populations drawn with the lens look).
cv::Mat RenderMixed(const MixedTruth& truth, const std::vector<std::uint8_t>& glass, cv::Size size, const RenderOptions& options,
                    std::mt19937_64& rng);

}  // namespace hopper::video
