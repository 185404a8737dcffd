#include "core/log.hpp"

#include <atomic>
#include <cstdio>
#include <mutex>

namespace hopper {
namespace {

void StderrSink(LogLevel level, std::string_view message) {
  std::fprintf(stderr, "hopper: %s: %.*s\n", ToString(level), static_cast<int>(message.size()), message.data());
}

std::mutex& SinkMutex() {
  static std::mutex m;
  return m;
}
LogSink& Sink() {
  static LogSink sink = StderrSink;
  return sink;
}
std::atomic<int> g_threshold{static_cast<int>(LogLevel::kInfo)};

}  // namespace

const char* ToString(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug: return "debug";
    case LogLevel::kInfo: return "info";
    case LogLevel::kWarning: return "warning";
    case LogLevel::kError: return "error";
  }
  return "unknown";
}

LogSink SetLogSink(LogSink sink) {
  std::lock_guard<std::mutex> lock(SinkMutex());
  LogSink previous = std::move(Sink());
  Sink() = sink ? std::move(sink) : LogSink(StderrSink);
  return previous;
}

void SetLogThreshold(LogLevel level) { g_threshold = static_cast<int>(level); }
LogLevel GetLogThreshold() { return static_cast<LogLevel>(g_threshold.load()); }

void Log(LogLevel level, std::string_view message) {
  if (static_cast<int>(level) < g_threshold.load()) return;
  std::lock_guard<std::mutex> lock(SinkMutex());
  Sink()(level, message);
}

}  // namespace hopper
