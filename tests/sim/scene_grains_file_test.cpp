// scene.grains_file as CSV or HDF5 (an H5MD frame as `hopper sim` writes it):
//   - the same grains from a CSV (mm) and from an H5MD file (SI) give bit-identical runs;
//   - a run restarted from the last frame of a trajectory starts exactly in the final state of
//     the run that wrote it (positions, velocities and spins by id), and grains_frame = 0 in
//     its initial state;
//   - bad files (missing dataset, wrong length, NaN, wrong unit, frame out of range) are
//     InputErrors naming the file, the dataset and the value; `hopper sim` exits 2 on them.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>

#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/provenance.hpp"
#include "core/units.hpp"
#include "sim/scene/h5md_writer.hpp"
#include "sim/scene/run.hpp"
#include "sim/scene/scene.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

// Three grains in mm and m/s, rad/s: two collide obliquely with spin, one lands on the wall.
struct Row {
  double x_mm, y_mm, vx, vy, omega, d_mm;
};
const Row kRows[] = {{0.0, 0.0, 0.5, 0.05, 20.0, 2.0}, {2.3, 0.4, -0.4, 0.0, 0.0, 1.5}, {8.0, -2.9, 0.0, -0.3, -5.0, 2.0}};

const char* kSceneHead = R"([scene]
kind = "grains"
grains_file = "GRAINS"
[gravity]
gravity_m_s2 = 2.5
[contact]
friction = 0.5
restitution = 0.7
[time]
step_s = 2e-7
duration_s = 4e-3
TRAJECTORY
[[wall]]
from_mm = [-20, -4]
to_mm = [20, -4]
)";

std::string SceneText(const std::string& grains, const std::string& extra = "", const std::string& time_extra = "") {
  std::string s = kSceneHead;
  s.replace(s.find("GRAINS"), 6, grains);
  s.replace(s.find("TRAJECTORY"), 10, time_extra);
  return s + extra;
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
}

void ExpectSameState(const Particles& a, const Particles& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(a.id[i], b.id[i]);
    EXPECT_EQ(a.x_m[i], b.x_m[i]);  // bit-identical, not just close
    EXPECT_EQ(a.y_m[i], b.y_m[i]);
    EXPECT_EQ(a.vx_m_s[i], b.vx_m_s[i]);
    EXPECT_EQ(a.vy_m_s[i], b.vy_m_s[i]);
    EXPECT_EQ(a.omega_rad_s[i], b.omega_rad_s[i]);
    EXPECT_EQ(a.radius_m[i], b.radius_m[i]);
  }
}

RunResult RunFile(const std::string& scene_path, const std::string& trajectory = "") {
  RunOptions o;
  o.provenance = MakeProvenance();
  o.threads = 1;
  if (!trajectory.empty()) o.trajectory_write_path = trajectory, o.trajectory_final_name = "t.h5";
  return RunScene(LoadScene(scene_path), o);
}

TEST(SceneGrainsFile, CsvAndHdf5WithTheSameGrainsGiveBitIdenticalRuns) {
  test::ScratchDir dir("scene_grains_file_same");
  WriteText(dir / "g.csv",
            "x_mm,y_mm,vx_m_s,vy_m_s,omega_rad_s,diameter_mm\n0,0,0.5,0.05,20,2\n2.3,0.4,-0.4,0,0,1.5\n8,-2.9,0,-0.3,-5,2\n");
  {
    const std::size_t n = std::size(kRows);
    std::vector<double> x, y, vx, vy, om, r;
    for (const Row& row : kRows) {
      x.push_back(MmToM(row.x_mm)), y.push_back(MmToM(row.y_mm)), vx.push_back(row.vx), vy.push_back(row.vy);
      om.push_back(row.omega), r.push_back(0.5 * MmToM(row.d_mm));
    }
    ASSERT_EQ(r.size(), n);
    H5mdWriter w(dir / "g.h5", "g.h5", MakeProvenance(), r, {0.0, 0.0});
    w.WriteFrame(0, 0.0, x, y, vx, vy, om);
    w.Close();
  }
  WriteText(dir / "csv.toml", SceneText("g.csv"));
  WriteText(dir / "h5.toml", SceneText("g.h5"));
  const Scene from_csv = LoadScene(dir / "csv.toml");
  const Scene from_h5 = LoadScene(dir / "h5.toml");
  ASSERT_EQ(from_h5.explicit_grains.size(), 3u);
  EXPECT_EQ(from_h5.explicit_grains[1].diameter_m, from_csv.explicit_grains[1].diameter_m);
  EXPECT_EQ(from_h5.explicit_grains[0].omega_rad_s, 20.0);
  const RunResult a = RunFile(dir / "csv.toml");
  const RunResult b = RunFile(dir / "h5.toml");
  ASSERT_EQ(a.status, ResultStatus::kCompleted) << a.message;
  ASSERT_EQ(b.status, ResultStatus::kCompleted) << b.message;
  // The grains touched (the run is not trivially free flight): they moved off their straight lines.
  EXPECT_NE(a.final_particles.omega_rad_s[a.final_particles.size() > 1 ? 1 : 0], 0.0);
  ExpectSameState(a.final_particles, b.final_particles);
}

TEST(SceneGrainsFile, RestartFromATrajectoryFrameStartsInThatState) {
  test::ScratchDir dir("scene_grains_file_restart");
  WriteText(dir / "g.csv",
            "x_mm,y_mm,vx_m_s,vy_m_s,omega_rad_s,diameter_mm\n0,0,0.5,0.05,20,2\n2.3,0.4,-0.4,0,0,1.5\n8,-2.9,0,-0.3,-5,2\n");
  WriteText(dir / "a.toml", SceneText("g.csv", "", "trajectory_interval_s = 1e-3"));
  const RunResult a = RunFile(dir / "a.toml", dir / "t.h5");
  ASSERT_EQ(a.status, ResultStatus::kCompleted) << a.message;
  ASSERT_EQ(a.trajectory_frames, 5);  // t = 0, 1, 2, 3, 4 ms
  // Last frame = final state of run a, rows by id.
  WriteText(dir / "b.toml", SceneText("t.h5"));
  const Scene b = LoadScene(dir / "b.toml");
  const Particles& p = a.final_particles;
  ASSERT_EQ(b.explicit_grains.size(), p.size());
  for (std::size_t i = 0; i < p.size(); ++i) {
    const ExplicitGrain& g = b.explicit_grains[p.id[i]];
    EXPECT_EQ(g.x_m, p.x_m[i]);
    EXPECT_EQ(g.y_m, p.y_m[i]);
    EXPECT_EQ(g.vx_m_s, p.vx_m_s[i]);
    EXPECT_EQ(g.vy_m_s, p.vy_m_s[i]);
    EXPECT_EQ(g.omega_rad_s, p.omega_rad_s[i]);
    EXPECT_EQ(0.5 * g.diameter_m, p.radius_m[i]);
  }
  // grains_frame = 0: the initial state (the CSV values in SI).
  WriteText(dir / "c.toml", SceneText("t.h5", "").replace(std::string(kSceneHead).find("grains_file"), 0, "grains_frame = 0\n"));
  const Scene c = LoadScene(dir / "c.toml");
  ASSERT_EQ(c.explicit_grains.size(), 3u);
  EXPECT_EQ(c.explicit_grains[1].x_m, MmToM(2.3));
  EXPECT_EQ(c.explicit_grains[0].omega_rad_s, 20.0);
  EXPECT_EQ(c.explicit_grains[2].vy_m_s, -0.3);
}

std::string ErrorOf(const std::string& dir_path, const std::string& file, const std::string& extra = "") {
  WriteText(dir_path + "/s.toml", SceneText(file).replace(std::string(kSceneHead).find("grains_file"), 0, extra));
  try {
    LoadScene(dir_path + "/s.toml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

// The grains CSV is read by the project's CSV reader (core/csv_read.hpp): every bad file names
// the file, the line, the column and the value.
TEST(SceneGrainsFile, BadCsvFilesNameFileLineColumnAndValue) {
  test::ScratchDir dir("scene_grains_file_bad_csv");
  const std::string d = dir.path().string();
  const auto error_of = [&](const std::string& text) {
    WriteText(dir / "g.csv", text);
    return ErrorOf(d, "g.csv");
  };
  EXPECT_NE(error_of("# grains\nx_mm,y_mm\n0,0\n1,2,3\n").find("g.csv:4: 3 cells, expected 2 as in the header (x_mm, y_mm)"),
            std::string::npos);
  EXPECT_NE(error_of("x_mm,y_mm,z_mm\n0,0,0\n").find("g.csv:1: unknown column \"z_mm\"; expected x_mm, y_mm"), std::string::npos);
  EXPECT_NE(error_of("\n# grains\nx_mm,diameter_mm\n0,2\n").find("g.csv:3: columns x_mm and y_mm are required"), std::string::npos);
  EXPECT_NE(error_of("x_mm,y_mm,diameter_mm\n0,0,2\n3,0,-1\n").find("g.csv:3: column \"diameter_mm\": -1 violates diameter_mm > 0"),
            std::string::npos);
  EXPECT_NE(error_of("x_mm,y_mm\n0,\"1,5\"\n").find("g.csv:2: column \"y_mm\": \"1,5\" is not a finite number (decimal point is '.')"),
            std::string::npos);
  EXPECT_NE(error_of("x_mm,y_mm\n0,\"1\n").find("g.csv:2: unterminated double quote"), std::string::npos);
  EXPECT_NE(error_of("# only comments\n").find("g.csv: no header row"), std::string::npos);
  EXPECT_NE(ErrorOf(d, "absent.csv").find("absent.csv: cannot open grains file"), std::string::npos);
  // Comments, blank lines, CRLF line ends, blanks and quotes around cells are read.
  EXPECT_EQ(error_of("# grains\r\n\r\n \"x_mm\" , y_mm\r\n0, 0\r\n# between\r\n3.5,\"1\"\r\n"), "(no error)");
  const Scene scene = LoadScene(dir / "s.toml");
  ASSERT_EQ(scene.explicit_grains.size(), 2u);
  EXPECT_EQ(scene.explicit_grains[1].x_m, MmToM(3.5));
  EXPECT_EQ(scene.explicit_grains[1].y_m, MmToM(1.0));
}

TEST(SceneGrainsFile, BadHdf5FilesNameFileDatasetAndValue) {
  test::ScratchDir dir("scene_grains_file_bad");
  const std::string d = dir.path().string();
  const auto make = [&](const std::string& name, bool with_position, std::size_t vel_rows, double x0, const std::string& unit) {
    H5File f = H5File::Create(dir / name);
    if (with_position) H5WriteDoubles(f.id(), "/particles/all/position/value", {x0, 0.0, 0.003, 0.0}, {1, 2, 2}, unit);
    if (vel_rows > 0)
      H5WriteDoubles(f.id(), "/particles/all/velocity/value", std::vector<double>(2 * vel_rows, 0.0), {1, vel_rows, 2}, "m s-1");
    f.Close();
  };
  make("missing.h5", false, 2, 0.0, "m");
  make("short.h5", true, 1, 0.0, "m");
  make("nan.h5", true, 2, std::numeric_limits<double>::quiet_NaN(), "m");
  make("mm.h5", true, 2, 0.0, "mm");
  make("good.h5", true, 2, 0.0, "m");

  const std::string missing = ErrorOf(d, "missing.h5");
  EXPECT_NE(missing.find("missing.h5: dataset /particles/all/position/value is missing"), std::string::npos) << missing;
  const std::string short_v = ErrorOf(d, "short.h5");
  EXPECT_NE(short_v.find("short.h5: dataset /particles/all/velocity/value has shape (1, 1, 2); expected (1, 2, 2)"), std::string::npos)
      << short_v;
  const std::string nan = ErrorOf(d, "nan.h5");
  EXPECT_NE(nan.find("nan.h5: dataset /particles/all/position/value, frame 0, row 0: x_m = nan is not a finite number"),
            std::string::npos)
      << nan;
  const std::string mm = ErrorOf(d, "mm.h5");
  EXPECT_NE(mm.find("mm.h5: dataset /particles/all/position/value has unit = \"mm\"; expected \"m\""), std::string::npos) << mm;
  const std::string frame = ErrorOf(d, "good.h5", "grains_frame = 3\n");
  EXPECT_NE(frame.find("scene.grains_frame = 3 but"), std::string::npos) << frame;
  EXPECT_NE(frame.find("good.h5 has 1 frames"), std::string::npos) << frame;
  const std::string absent = ErrorOf(d, "nothere.h5");
  EXPECT_NE(absent.find("nothere.h5: cannot open grains file"), std::string::npos) << absent;
  WriteText(dir / "g.csv", "x_mm,y_mm\n0,0\n");
  const std::string csv_frame = ErrorOf(d, "g.csv", "grains_frame = 0\n");
  EXPECT_NE(csv_frame.find("grains_frame applies to an HDF5 grains_file"), std::string::npos) << csv_frame;
  EXPECT_EQ(ErrorOf(d, "good.h5"), "(no error)");

  // On the command line: exit 2, the message on stderr, nothing written.
  ErrorOf(d, "nan.h5");
  const test::CommandResult r = test::RunHopper("sim " + (dir / "s.toml") + " --out " + (dir / "out"));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("nan.h5: dataset /particles/all/position/value, frame 0, row 0: x_m = nan"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir / "out"));
}

}  // namespace
}  // namespace hopper::sim
