// TOML configuration: every kind of bad file gives a message with the location and throws
// InputError (which apps turn into exit status 2).
#include "core/config.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include <fstream>

#include "core/error.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

TEST(Config, ReadsValuesAndDefaults) {
  ConfigFile file = ConfigFile::FromString("[geometry]\noutlet_mm = 18\nwidth_mm = 78.5\nname = \"paper\"\n", "s.toml");
  ConfigTable g = file.Root().Table("geometry");
  EXPECT_DOUBLE_EQ(g.Double("outlet_mm"), 18.0);  // an integer is accepted as a number
  EXPECT_DOUBLE_EQ(g.Double("width_mm", 1.0), 78.5);
  EXPECT_DOUBLE_EQ(g.Double("height_mm", 450.0), 450.0);
  EXPECT_EQ(g.String("name"), "paper");
  EXPECT_NO_THROW(file.RejectUnknownKeys());
}

TEST(Config, UnknownKeyNamesFileLineAndValidKeys) {
  ConfigFile file = ConfigFile::FromString("[geometry]\noutlet_mm = 18\noutlet_mn = 20\n", "s.toml");
  ConfigTable g = file.Root().Table("geometry");
  g.Double("outlet_mm", 18.0);
  const std::string msg = test::InputErrorOf([&] { file.RejectUnknownKeys(); });
  EXPECT_NE(msg.find("s.toml:3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("geometry.outlet_mn"), std::string::npos) << msg;
  EXPECT_NE(msg.find("outlet_mm"), std::string::npos) << msg;  // lists the valid keys
}

TEST(Config, UnknownTableIsRejected) {
  ConfigFile file = ConfigFile::FromString("[geometry]\noutlet_mm = 18\n[geometri]\nx = 1\n", "s.toml");
  file.Root().Table("geometry").Double("outlet_mm", 1.0);
  const std::string msg = test::InputErrorOf([&] { file.RejectUnknownKeys(); });
  EXPECT_NE(msg.find("s.toml:3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("geometri"), std::string::npos) << msg;
}

TEST(Config, WrongTypeNamesKeyValueAndExpectation) {
  ConfigFile file = ConfigFile::FromString("[geometry]\n\noutlet_mm = \"18\"\n", "s.toml");
  const std::string msg = test::InputErrorOf([&] { file.Root().Table("geometry").Double("outlet_mm", 1.0); });
  EXPECT_NE(msg.find("s.toml:3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("geometry.outlet_mm = \"18\""), std::string::npos) << msg;
  EXPECT_NE(msg.find("expected a number"), std::string::npos) << msg;
}

TEST(Config, OutOfRangeValueStatesTheRule) {
  ConfigFile file = ConfigFile::FromString("[contact]\nrestitution = 1.3\n", "s.toml");
  ConfigTable c = file.Root().Table("contact");
  const double e = c.Double("restitution", 0.9);
  const std::string msg = test::InputErrorOf([&] { c.Check("restitution", e > 0 && e <= 1, "0 < e <= 1"); });
  EXPECT_EQ(msg, "s.toml:2: contact.restitution = 1.3 violates 0 < e <= 1");
}

TEST(Config, BrokenTomlGivesLineAndColumn) {
  const std::string msg = test::InputErrorOf([] { ConfigFile::FromString("[geometry]\noutlet_mm = = 3\n", "s.toml"); });
  EXPECT_NE(msg.find("s.toml:2:"), std::string::npos) << msg;
  EXPECT_NE(msg.find("invalid TOML"), std::string::npos) << msg;
}

TEST(Config, MissingFileIsNamed) {
  const std::string msg = test::InputErrorOf([] { ConfigFile::Load("/nonexistent/scene.toml"); });
  EXPECT_NE(msg.find("/nonexistent/scene.toml"), std::string::npos) << msg;
  EXPECT_NE(msg.find("cannot open"), std::string::npos) << msg;
}

TEST(Config, LoadKeepsTheTextForProvenance) {
  test::ScratchDir dir("config_load");
  const std::string path = dir / "a.toml";
  std::ofstream(path) << "seed = 7\n";
  ConfigFile file = ConfigFile::Load(path);
  EXPECT_EQ(file.text(), "seed = 7\n");
  EXPECT_EQ(file.Root().Int("seed"), 7);
}

TEST(Config, ChoiceListsValidSpellings) {
  ConfigFile file = ConfigFile::FromString("model = \"herts\"\n", "s.toml");
  const std::string msg = test::InputErrorOf([&] { file.Root().Choice("model", "hertz", {"hertz", "hooke"}); });
  EXPECT_NE(msg.find("hertz, hooke"), std::string::npos) << msg;
  EXPECT_NE(msg.find("s.toml:1"), std::string::npos) << msg;
}

TEST(Config, DoubleOrWordAcceptsAuto) {
  ConfigFile file = ConfigFile::FromString("a = \"auto\"\nb = 1e-6\nc = \"fast\"\n", "s.toml");
  ConfigTable r = file.Root();
  EXPECT_FALSE(r.DoubleOrWord("a", "auto", 1.0).has_value());
  EXPECT_DOUBLE_EQ(*r.DoubleOrWord("b", "auto", std::nullopt), 1e-6);
  EXPECT_THROW(r.DoubleOrWord("c", "auto", std::nullopt), InputError);
}

TEST(Config, ArrayOfTablesKeysAreChecked) {
  ConfigFile file = ConfigFile::FromString("[[grain]]\nx_mm = 1\n[[grain]]\nx_mm = 2\ny_mn = 3\n", "s.toml");
  for (const ConfigTable& g : file.Root().TableArray("grain")) g.Double("x_mm");
  const std::string msg = test::InputErrorOf([&] { file.RejectUnknownKeys(); });
  EXPECT_NE(msg.find("s.toml:5"), std::string::npos) << msg;
  EXPECT_NE(msg.find("y_mn"), std::string::npos) << msg;
}

}  // namespace
}  // namespace hopper

namespace hopper {
namespace {

TEST(Config, DirectoryIsNotAnEmptyConfiguration) {
  // An ifstream opens a directory and reads nothing: it must not become an empty (all-default) file.
  const std::string dir = std::filesystem::temp_directory_path().string();
  try {
    ConfigFile::Load(dir);
    FAIL() << "a directory was read as a configuration file";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("is a directory"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(dir), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace hopper
