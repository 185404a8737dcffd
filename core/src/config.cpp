#include "core/config.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include "core/error.hpp"

namespace hopper {
namespace {

std::string ReadWholeFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))  // an ifstream opens a directory and reads nothing
    throw InputError(fmt::format("{}: is a directory; expected a configuration file (TOML)", path));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(fmt::format("{}: cannot open configuration file (does it exist and is it readable?)", path));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw InputError(fmt::format("{}: error while reading the file", path));
  return ss.str();
}

std::string NodeText(const toml::node& node) {
  std::ostringstream ss;
  if (node.is_string()) {
    ss << '"' << *node.value<std::string>() << '"';
  } else if (node.is_table()) {
    ss << "{table}";
  } else {
    node.visit([&](auto&& n) { ss << n; });
  }
  return ss.str();
}

std::string Join(const std::set<std::string>& keys) {
  std::string out;
  for (const auto& k : keys) {
    if (!out.empty()) out += ", ";
    out += k;
  }
  return out.empty() ? "(none)" : out;
}

}  // namespace

ConfigFile ConfigFile::FromString(const std::string& text, const std::string& name) {
  ConfigFile file;
  file.state_ = std::make_shared<State>();
  file.state_->path = name;
  file.state_->text = text;
  try {
    file.state_->root = toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    const auto& begin = e.source().begin;
    throw InputError(fmt::format("{}:{}:{}: invalid TOML: {}", name, begin.line, begin.column, e.description()));
  }
  return file;
}

ConfigFile ConfigFile::Load(const std::string& path) { return FromString(ReadWholeFile(path), path); }

ConfigTable ConfigFile::Root() const { return ConfigTable(state_, &state_->root, ""); }

void ConfigFile::RejectUnknownKeys() const {
  // Walk the tree in file order; report the first key never asked for.
  struct Found {
    std::size_t line = 0;
    std::string message;
  };
  std::optional<Found> first;
  std::function<void(const toml::table&, const std::string&)> walk = [&](const toml::table& t, const std::string& prefix) {
    const auto asked_it = state_->asked.find(prefix);
    for (const auto& [k, node] : t) {
      const std::string key(k.str());
      const std::string dotted = prefix.empty() ? key : prefix + "." + key;
      const bool asked = asked_it != state_->asked.end() && asked_it->second.count(key);
      if (!asked) {
        const std::size_t line = node.source().begin.line;
        if (!first || line < first->line) {
          std::string valid = asked_it == state_->asked.end() ? std::string("(this table is not used)") : Join(asked_it->second);
          first = Found{line, fmt::format("{}:{}: unknown key '{}'{}; valid keys here: {}", state_->path, line, dotted,
                                          prefix.empty() ? "" : fmt::format(" in [{}]", prefix), valid)};
        }
        continue;
      }
      if (const toml::table* sub = node.as_table()) {
        walk(*sub, dotted);
      } else if (const toml::array* arr = node.as_array(); arr && arr->is_array_of_tables()) {
        for (std::size_t i = 0; i < arr->size(); ++i) walk(*arr->get(i)->as_table(), fmt::format("{}[{}]", dotted, i));
      }
    }
  };
  walk(state_->root, "");
  if (first) throw InputError(first->message);
}

std::vector<std::string> ConfigFile::AskedKeys() const {
  std::vector<std::string> keys;
  for (const auto& [table, asked] : state_->asked)
    for (const std::string& key : asked) keys.push_back(table.empty() ? key : table + "." + key);
  std::sort(keys.begin(), keys.end());
  return keys;
}

ConfigTable::ConfigTable(std::shared_ptr<ConfigFile::State> state, const toml::table* table, std::string path)
    : state_(std::move(state)), table_(table), path_(std::move(path)) {
  state_->asked[path_];  // a table that is read at all is known
}

const toml::node* ConfigTable::Get(const std::string& key) const {
  state_->asked[path_].insert(key);
  if (!table_) return nullptr;
  return table_->get(key);
}

std::string ConfigTable::Name(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

std::string ConfigTable::Where(const std::string& key) const {
  const toml::node* node = table_ ? table_->get(key) : nullptr;
  if (node) return fmt::format("{}:{}", state_->path, node->source().begin.line);
  if (table_ && table_->source().begin.line > 0) return fmt::format("{}:{}", state_->path, table_->source().begin.line);
  return state_->path;
}

std::string ConfigTable::ValueText(const std::string& key) const {
  const toml::node* node = table_ ? table_->get(key) : nullptr;
  return node ? NodeText(*node) : std::string("(default)");
}

void ConfigTable::WrongType(const std::string& key, const char* expected) const {
  throw InputError(fmt::format("{}: {} = {} has the wrong type: expected {}", Where(key), Name(key), ValueText(key), expected));
}

void ConfigTable::Check(const std::string& key, bool ok, const std::string& rule) const {
  if (ok) return;
  throw InputError(fmt::format("{}: {} = {} violates {}", Where(key), Name(key), ValueText(key), rule));
}

bool ConfigTable::Has(const std::string& key) const { return Get(key) != nullptr; }

double ConfigTable::Double(const std::string& key) const {
  const toml::node* node = Get(key);
  if (!node) throw InputError(fmt::format("{}: missing required key {} (a number)", Where(key), Name(key)));
  if (auto v = node->value_exact<double>()) return *v;
  if (auto v = node->value_exact<std::int64_t>()) return static_cast<double>(*v);
  WrongType(key, "a number");
}

double ConfigTable::Double(const std::string& key, double fallback) const { return Has(key) ? Double(key) : fallback; }

std::int64_t ConfigTable::Int(const std::string& key) const {
  const toml::node* node = Get(key);
  if (!node) throw InputError(fmt::format("{}: missing required key {} (an integer)", Where(key), Name(key)));
  if (auto v = node->value_exact<std::int64_t>()) return *v;
  WrongType(key, "an integer");
}

std::int64_t ConfigTable::Int(const std::string& key, std::int64_t fallback) const { return Has(key) ? Int(key) : fallback; }

bool ConfigTable::Bool(const std::string& key, bool fallback) const {
  const toml::node* node = Get(key);
  if (!node) return fallback;
  if (auto v = node->value_exact<bool>()) return *v;
  WrongType(key, "true or false");
}

std::string ConfigTable::String(const std::string& key) const {
  const toml::node* node = Get(key);
  if (!node) throw InputError(fmt::format("{}: missing required key {} (a string)", Where(key), Name(key)));
  if (auto v = node->value_exact<std::string>()) return *v;
  WrongType(key, "a string");
}

std::string ConfigTable::String(const std::string& key, const std::string& fallback) const {
  return Has(key) ? String(key) : fallback;
}

std::string ConfigTable::Choice(const std::string& key, const std::string& fallback,
                                const std::vector<std::string>& allowed) const {
  const std::string value = String(key, fallback);
  for (const auto& a : allowed)
    if (a == value) return value;
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
  throw InputError(fmt::format("{}: {} = \"{}\" is not one of: {}", Where(key), Name(key), value, list));
}

std::vector<double> ConfigTable::DoubleArray(const std::string& key) const {
  const toml::node* node = Get(key);
  if (!node) throw InputError(fmt::format("{}: missing required key {} (an array of numbers)", Where(key), Name(key)));
  const toml::array* arr = node->as_array();
  if (!arr) WrongType(key, "an array of numbers");
  std::vector<double> out;
  for (const auto& el : *arr) {
    if (auto v = el.value_exact<double>()) {
      out.push_back(*v);
    } else if (auto w = el.value_exact<std::int64_t>()) {
      out.push_back(static_cast<double>(*w));
    } else {
      WrongType(key, "an array of numbers");
    }
  }
  return out;
}

std::vector<double> ConfigTable::DoubleArray(const std::string& key, const std::vector<double>& fallback) const {
  return Has(key) ? DoubleArray(key) : fallback;
}

std::optional<double> ConfigTable::DoubleOrWord(const std::string& key, const std::string& word,
                                                std::optional<double> fallback) const {
  const toml::node* node = Get(key);
  if (!node) return fallback;
  if (auto s = node->value_exact<std::string>()) {
    if (*s == word) return std::nullopt;
    throw InputError(fmt::format("{}: {} = \"{}\" is neither a number nor \"{}\"", Where(key), Name(key), *s, word));
  }
  if (auto v = node->value_exact<double>()) return *v;
  if (auto v = node->value_exact<std::int64_t>()) return static_cast<double>(*v);
  WrongType(key, fmt::format("a number or \"{}\"", word).c_str());
}

bool ConfigTable::HasTable(const std::string& key) const {
  const toml::node* node = table_ ? table_->get(key) : nullptr;
  return node && node->is_table();
}

ConfigTable ConfigTable::Table(const std::string& key) const {
  const toml::node* node = Get(key);
  if (node && !node->is_table()) WrongType(key, "a table");
  return ConfigTable(state_, node ? node->as_table() : nullptr, Name(key));
}

std::vector<ConfigTable> ConfigTable::TableArray(const std::string& key) const {
  const toml::node* node = Get(key);
  std::vector<ConfigTable> out;
  if (!node) return out;
  const toml::array* arr = node->as_array();
  if (!arr || !arr->is_array_of_tables()) WrongType(key, "an array of tables ([[...]])");
  for (std::size_t i = 0; i < arr->size(); ++i)
    out.emplace_back(state_, arr->get(i)->as_table(), fmt::format("{}[{}]", Name(key), i));
  return out;
}

}  // namespace hopper
