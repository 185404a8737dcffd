// The flow-rate block of docs/formats.md in real outputs of the built `hopper`: a simulation
// (results.json, results.h5), a load-cell campaign (files/*.json, campaign.csv) and a tracked
// synthetic video (tracks.json, tracks.h5) must all carry the same keys with the same meaning:
// a status word, Q, σ_Q, a [low, high] 95 % interval equal to Q ∓ t(0.975, ν) σ_Q (GSL's
// Student t evaluated here, independently of the writer), ν, the method, the window, and the
// g/s values at one grain mass; the HDF5 copy equal to the JSON one.
#include <gtest/gtest.h>
#include <gsl/gsl_cdf.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/error.hpp"
#include "core/flow_result.hpp"
#include "core/h5.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

json ReadJson(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  return json::parse(in);
}

// Every key present, the reader accepts the block, and the numbers are consistent.
void CheckBlock(const json& j, const std::string& where, const std::string& expected_method_prefix) {
  SCOPED_TRACE(where);
  for (const std::string& k : FlowRateJsonKeys()) EXPECT_TRUE(j.contains(k)) << "missing " << k;
  const FlowRate q = ReadFlowRateJson(j, where);
  ASSERT_TRUE(j.at("status").is_string());
  EXPECT_TRUE(ParseResultStatus(j.at("status").get<std::string>()).has_value()) << j.at("status");
  if (!q.steady()) {
    for (const std::string& k : FlowRateJsonKeys())
      if (k != "status") EXPECT_TRUE(j.at(k).is_null()) << k << " = " << j.at(k).dump() << " without a steady Q";
    return;
  }
  EXPECT_GT(q.q_grains_s, 0.0);
  EXPECT_GT(q.se_grains_s, 0.0);
  EXPECT_EQ(q.method.rfind(expected_method_prefix, 0), 0u) << q.method;
  ASSERT_TRUE(j.at("Q_ci95_grains_per_s").is_array());
  const double t = std::isfinite(q.dof) ? gsl_cdf_tdist_Pinv(0.975, q.dof) : gsl_cdf_ugaussian_Pinv(0.975);
  EXPECT_NEAR(q.ci95_low_grains_s, q.q_grains_s - t * q.se_grains_s, 1e-9 * q.q_grains_s);
  EXPECT_NEAR(q.ci95_high_grains_s, q.q_grains_s + t * q.se_grains_s, 1e-9 * q.q_grains_s);
  EXPECT_LT(q.window_start_s, q.window_end_s);
  if (j.at("Q_g_per_s").is_number()) {  // one grain mass behind every g/s value
    const double m = j.at("Q_g_per_s").get<double>() / q.q_grains_s;
    EXPECT_NEAR(j.at("Q_se_g_per_s").get<double>(), m * q.se_grains_s, 1e-9 * m * q.se_grains_s);
    EXPECT_NEAR(j.at("Q_ci95_g_per_s")[0].get<double>(), m * q.ci95_low_grains_s, 1e-9 * m * q.q_grains_s);
    EXPECT_NEAR(j.at("Q_ci95_g_per_s")[1].get<double>(), m * q.ci95_high_grains_s, 1e-9 * m * q.q_grains_s);
  }
}

void ExpectSame(const FlowRate& a, const FlowRate& b, const std::string& where) {
  SCOPED_TRACE(where);
  EXPECT_EQ(a.status, b.status);
  const auto same = [](double x, double y) { return (std::isnan(x) && std::isnan(y)) || x == y; };
  EXPECT_TRUE(same(a.q_grains_s, b.q_grains_s)) << a.q_grains_s << " " << b.q_grains_s;
  EXPECT_TRUE(same(a.se_grains_s, b.se_grains_s));
  EXPECT_TRUE(same(a.ci95_low_grains_s, b.ci95_low_grains_s));
  EXPECT_TRUE(same(a.ci95_high_grains_s, b.ci95_high_grains_s));
  EXPECT_TRUE(same(a.dof, b.dof));
  EXPECT_TRUE(same(a.window_start_s, b.window_start_s));
  EXPECT_TRUE(same(a.window_end_s, b.window_end_s));
  EXPECT_EQ(a.method, b.method);
}

TEST(Schema, SimulationResultsCarryTheBlock) {
  test::ScratchDir dir("schema_sim");
  const std::string out = dir / "quick";
  const auto r = test::RunHopper("--quiet sim " + test::SourceDir() + "/data_samples/scenes/quick.toml --duration-s 0.6 --out " + out);
  ASSERT_EQ(r.status, 0) << r.err;
  const json j = ReadJson(out + "/results.json");
  CheckBlock(j, out + "/results.json", "blocking");
  EXPECT_EQ(j.at("status"), "steady") << j.at("message");
  H5File h5 = H5File::OpenRead(out + "/results.h5");
  ExpectSame(ReadFlowRateJson(j, "results.json"), ReadFlowRateH5(h5.id(), "/results", out + "/results.h5"), "results.h5");
}

TEST(Schema, LoadCellCampaignCarriesTheBlock) {
  test::ScratchDir dir("schema_loadcell");
  const auto gen = test::RunHopper("--quiet synth loadcell --campaign " + dir.path().string() +
                                   " --outlet-mm 18 --wb-over-d 1,10 --repeats 2 --q0-grains-s 477 --beta1 0.29 --beta2 1.3 --seed 5");
  ASSERT_EQ(gen.status, 0) << gen.err;
  const std::string out = dir / "out";
  const auto r = test::RunHopper("--quiet rate --manifest " + (dir / "manifest.toml") + " --out " + out);
  ASSERT_EQ(r.status, 0) << r.err;
  int files = 0;
  for (const fs::directory_entry& e : fs::directory_iterator(out + "/files")) {
    const json j = ReadJson(e.path().string());
    CheckBlock(j, e.path().string(), "batch_sandwich");
    EXPECT_EQ(j.at("status"), "steady");
    EXPECT_DOUBLE_EQ(j.at("Q_se_dof").get<double>(), j.at("error_batches").get<double>() - 1.0);
    ++files;
  }
  EXPECT_EQ(files, 4);
}

TEST(Schema, TrackedVideoCarriesTheBlock) {
  test::ScratchDir dir("schema_video");
  const auto gen = test::RunHopper("--quiet synth video --out " + dir.path().string() + " --frames 60 --width-px 200 --height-px 140 --seed 4");
  ASSERT_EQ(gen.status, 0) << gen.err;
  const auto r = test::RunHopper("--quiet track " + (dir / "clip.mkv") + " --config " + (dir / "track.toml") + " --out " +
                                 (dir / "out/tracks.h5"));
  ASSERT_EQ(r.status, 0) << r.err;
  const json j = ReadJson(dir / "out/tracks.json");
  ASSERT_TRUE(j.contains("flow_rate"));
  CheckBlock(j.at("flow_rate"), "tracks.json flow_rate", "");
  EXPECT_EQ(j.at("flow_rate").at("status"), "steady");
  EXPECT_TRUE(j.at("flow_rate").at("Q_g_per_s").is_null()) << "the video knows no grain mass";
  const std::string method = j.at("flow_rate").at("Q_se_method");
  EXPECT_TRUE(method == "blocking" || method == "poisson") << method;
  H5File h5 = H5File::OpenRead(dir / "out/tracks.h5");
  ExpectSame(ReadFlowRateJson(j.at("flow_rate"), "tracks.json"), ReadFlowRateH5(h5.id(), "/flow_rate", "tracks.h5"), "tracks.h5");
}

// The reader rejects what the schema forbids: a half-width where a pair belongs, an unknown
// status word, a missing key; and the status words round-trip.
TEST(Schema, ReaderRejectsOtherShapes) {
  json j;
  AddFlowRateJson(MakeFlowRate(ResultStatus::kSteady, 250.0, 5.0, 40.0, "blocking", 0.3, 10.0, 3.27e-5), &j);
  EXPECT_NO_THROW(ReadFlowRateJson(j, "ok"));
  json half = j;
  half["Q_ci95_grains_per_s"] = 10.1;
  EXPECT_THROW(ReadFlowRateJson(half, "half"), InputError);
  json word = j;
  word["status"] = "fine";
  EXPECT_THROW(ReadFlowRateJson(word, "word"), InputError);
  json missing = j;
  missing.erase("window_s");
  EXPECT_THROW(ReadFlowRateJson(missing, "missing"), InputError);
  for (const std::string& w : ResultStatusWords()) EXPECT_EQ(ToString(*ParseResultStatus(w)), w);
}

}  // namespace
}  // namespace hopper
