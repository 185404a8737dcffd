// The load-cell tests' common step: a synthetic log with known truth (exp/loadcell/synthetic.hpp)
// and its flow-rate estimate with the default options, or the message of the InputError with
// which the estimator rejects the log.
#pragma once

#include <string>

#include "core/error.hpp"
#include "exp/loadcell/flow_rate.hpp"
#include "exp/loadcell/synthetic.hpp"

namespace hopper::loadcell {

struct SyntheticEstimate {
  SyntheticLoadcellTruth truth;
  FlowRateResult result;  // default-constructed when rejected
  std::string rejected;   // the InputError's message; empty when the log was accepted
};

inline SyntheticEstimate EstimateSyntheticLog(const SyntheticLoadcellOptions& options) {
  SyntheticEstimate e;
  const LoadcellLog log = GenerateSyntheticLog(options, &e.truth);
  try {
    e.result = EstimateFlowRate(log, FlowRateOptions{});
  } catch (const InputError& error) {
    e.rejected = error.what();
  }
  return e;
}

}  // namespace hopper::loadcell
