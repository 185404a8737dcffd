// The figure builder of hopper report (figure_builder.hpp): data file, gnuplot script, SVG.
#include "report/figure_builder.hpp"

#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "core/output.hpp"

namespace hopper::report {

namespace fs = std::filesystem;
using nlohmann::json;

std::string Gp(const std::string& text) {
  std::string s;
  for (char c : text) {
    if (c == '\'') {
      s += "''";
      continue;
    }
    if (c == '_' || c == '^' || c == '{' || c == '}' || c == '@' || c == '&' || c == '~') s += '\\';
    s += c;
  }
  return s;
}

std::string Shown(const json& report, const std::string& path) {
  const std::string base = report.value("report_dir", std::string());
  if (!base.empty() && path.size() > base.size() + 1 && path.rfind(base + "/", 0) == 0) return path.substr(base.size() + 1);
  return path;
}

Builder::Builder(std::string id, std::string title, int width, int height) : width_(width), height_(height) {
  fig_.id = std::move(id);
  fig_.title = std::move(title);
}

int Builder::Add(Block b) {
  if (b.rows.empty()) return -1;
  blocks_.push_back(std::move(b));
  return static_cast<int>(blocks_.size()) - 1;
}

void Builder::Script(const std::string& s) {
  script_ += s;
  if (s.empty() || s.back() != '\n') script_ += '\n';
}

Figure Builder::Missing(const std::string& why) {
  fig_.made = false;
  fig_.missing = why;
  return fig_;
}

namespace {

std::string Cell(double v) { return std::isfinite(v) ? fmt::format("{:.10g}", v) : "NaN"; }

}  // namespace

std::string Builder::DataText() const {
  std::string s = fmt::format("# data of figure {} ({}), written by hopper report\n", fig_.id, fig_.title);
  for (std::size_t k = 0; k < blocks_.size(); ++k) {
    const Block& b = blocks_[k];
    if (k > 0) s += "\n\n";
    s += fmt::format("# [index {}] {}\n# ", k, b.what);
    for (std::size_t c = 0; c < b.columns.size(); ++c) {
      if (c) s += ' ';
      s += b.columns[c];
    }
    s += '\n';
    for (std::size_t r = 0; r < b.rows.size(); ++r) {
      for (std::size_t c = 0; c < b.rows[r].size(); ++c) {
        if (c) s += ' ';
        s += Cell(b.rows[r][c]);
      }
      s += '\n';
      if (b.scanlines && b.row_length > 0 && (r + 1) % b.row_length == 0 && r + 1 < b.rows.size()) s += '\n';
    }
  }
  return s;
}

namespace {

std::string ReadAll(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Runs `gnuplot script` in `dir`; throws with gnuplot's stderr when it fails.
void RunGnuplot(const std::string& gnuplot, const std::string& dir, const std::string& script) {
  const std::string err_path = (fs::path(dir) / ("." + script + ".stderr")).string();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("hopper report: cannot start gnuplot (fork failed)");
  if (pid == 0) {
    if (chdir(dir.c_str()) != 0) _exit(126);
    FILE* e = std::freopen(err_path.c_str(), "w", stderr);
    (void)e;
    execlp(gnuplot.c_str(), gnuplot.c_str(), script.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  const std::string err = ReadAll(err_path);
  fs::remove(err_path);
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code == 127)
    throw std::runtime_error(fmt::format("hopper report: cannot run \"{}\" (install gnuplot: Debian gnuplot-nox)", gnuplot));
  if (code != 0)
    throw std::runtime_error(fmt::format("hopper report: gnuplot failed on {}/{} (exit {}): {}", dir, script, code, err));
}

}  // namespace

Figure Builder::Render(const std::string& dir, const std::string& gnuplot) {
  const std::string dat = fig_.id + ".dat", gp = fig_.id + ".gp", svg = fig_.id + ".svg";
  const std::string tmp_svg = fmt::format(".{}.tmp-{}", svg, getpid());
  WriteTextAtomic((fs::path(dir) / dat).string(), DataText(), true);
  std::string s = fmt::format("# figure {} ({}) of hopper report: gnuplot {}\n", fig_.id, fig_.title, gp);
  s += fmt::format("set terminal svg enhanced size {},{} dynamic font 'sans,11' background rgb 'white'\n", width_, height_);
  s += "set encoding utf8\n";
  s += fmt::format("set output '{}'\n", tmp_svg);
  s += fmt::format("dat = '{}'\n", dat);
  s += "set grid lc rgb '#dddddd'\nset key opaque box lc rgb '#bbbbbb'\nset border lw 1\n";
  s += script_;
  s += "unset output\n";
  WriteTextAtomic((fs::path(dir) / gp).string(), s, true);
  RunGnuplot(gnuplot, dir, gp);
  fig_.svg = ReadAll((fs::path(dir) / tmp_svg).string());
  fs::remove(fs::path(dir) / tmp_svg);
  if (fig_.svg.find("<svg") == std::string::npos)
    throw std::runtime_error(fmt::format("hopper report: gnuplot wrote no SVG for {}/{}", dir, gp));
  WriteTextAtomic((fs::path(dir) / svg).string(), fig_.svg, true);
  fig_.made = true;
  return fig_;
}

}  // namespace hopper::report
