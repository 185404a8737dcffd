// TOML configuration reading with locations, types, ranges and unknown-key rejection.
//
// One place parses and validates; callers convert to SI right after reading (keys carry their
// unit in the name, e.g. `outlet_mm`, `youngs_modulus_Pa`). Every key that a reader asks for,
// present or not, becomes a valid key of its table; RejectUnknownKeys() then reports any key in
// the file that nobody asked for, so a typo never falls back silently to a default.
//
//   hopper::ConfigFile file = hopper::ConfigFile::Load("scene.toml");   // InputError if missing/broken
//   hopper::ConfigTable geometry = file.Root().Table("geometry");
//   double d_m = 1e-3 * geometry.Double("outlet_mm", 18.0);
//   geometry.Check("outlet_mm", d_m > 0, "outlet_mm > 0");               // file:line: geometry.outlet_mm = -1 violates outlet_mm > 0
//   file.RejectUnknownKeys();
//
// Error text: "scene.toml:12: geometry.outlet_mm = -1 violates outlet_mm > 0".
#pragma once

#include <toml++/toml.h>

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace hopper {

class ConfigTable;

class ConfigFile {
 public:
  // Reads and parses a TOML file. Throws InputError naming the file (and line/column for
  // syntax errors) when it is missing, unreadable or not valid TOML.
  static ConfigFile Load(const std::string& path);
  // Parses TOML text; `name` is used in messages in place of a path.
  static ConfigFile FromString(const std::string& text, const std::string& name);

  ConfigTable Root() const;
  const std::string& path() const { return state_->path; }
  // The file's text as read (recorded as provenance in every output).
  const std::string& text() const { return state_->text; }
  // Throws InputError for the first key (in file order) that no reader asked for.
  void RejectUnknownKeys() const;
  // Every key a reader asked for so far, present or not, as dotted names in sorted order
  // ("geometry.outlet_mm", "grain[0].x_mm"; a table asked for by Table() is a key of its parent).
  std::vector<std::string> AskedKeys() const;

  struct State {
    std::string path;
    std::string text;
    toml::table root;
    std::map<std::string, std::set<std::string>> asked;  // table path -> keys asked for
  };

 private:
  std::shared_ptr<State> state_;
};

class ConfigTable {
 public:
  ConfigTable(std::shared_ptr<ConfigFile::State> state, const toml::table* table, std::string path);

  bool Has(const std::string& key) const;
  // Numbers (integers are accepted where a double is asked for).
  double Double(const std::string& key) const;
  double Double(const std::string& key, double fallback) const;
  std::int64_t Int(const std::string& key) const;
  std::int64_t Int(const std::string& key, std::int64_t fallback) const;
  bool Bool(const std::string& key, bool fallback) const;
  std::string String(const std::string& key) const;
  std::string String(const std::string& key, const std::string& fallback) const;
  // A string that must be one of `allowed`; the error lists the valid spellings.
  std::string Choice(const std::string& key, const std::string& fallback, const std::vector<std::string>& allowed) const;
  std::vector<double> DoubleArray(const std::string& key) const;
  std::vector<double> DoubleArray(const std::string& key, const std::vector<double>& fallback) const;
  // Either a number or the string `word` (e.g. time_step_s = "auto"): returns nullopt for `word`.
  std::optional<double> DoubleOrWord(const std::string& key, const std::string& word, std::optional<double> fallback) const;

  // Sub-tables. Table() of a missing table gives an empty table (all defaults).
  ConfigTable Table(const std::string& key) const;
  bool HasTable(const std::string& key) const;
  // Array of tables ([[grains]]).
  std::vector<ConfigTable> TableArray(const std::string& key) const;

  // Throws InputError "file:line: table.key = value violates rule" when !ok.
  void Check(const std::string& key, bool ok, const std::string& rule) const;
  // "file:line" of the key (or of the table when the key is absent).
  std::string Where(const std::string& key) const;
  // Dotted name of `key` in this table, e.g. "geometry.outlet_mm".
  std::string Name(const std::string& key) const;
  // The value of `key` as written in TOML, for messages.
  std::string ValueText(const std::string& key) const;
  const std::string& path() const { return path_; }

 private:
  const toml::node* Get(const std::string& key) const;  // marks the key as asked for
  [[noreturn]] void WrongType(const std::string& key, const char* expected) const;

  std::shared_ptr<ConfigFile::State> state_;
  const toml::table* table_;  // may be null for an absent table
  std::string path_;          // dotted path of this table ("" for root)
};

}  // namespace hopper
