// A small levelled logger with a replaceable sink (MercuryDPM Logger.h).
// Library code never writes to std::cout; it logs here. The default sink writes
// "hopper: warning: ..." to stderr for levels >= the threshold (default kInfo).
//
//   hopper::LogWarning("{}: {} dropped samples", path, n);
//   auto previous = hopper::SetLogSink([&](hopper::LogLevel l, std::string_view m) { seen.push_back(...); });
#pragma once

#include <fmt/format.h>

#include <functional>
#include <string>
#include <string_view>

namespace hopper {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3 };

const char* ToString(LogLevel level);

using LogSink = std::function<void(LogLevel, std::string_view)>;

// Replaces the sink; returns the previous one (so tests can restore it).
LogSink SetLogSink(LogSink sink);
// Messages below this level are dropped before reaching the sink.
void SetLogThreshold(LogLevel level);
LogLevel GetLogThreshold();
void Log(LogLevel level, std::string_view message);

template <typename... Args>
void LogDebug(fmt::format_string<Args...> f, Args&&... args) {
  if (GetLogThreshold() <= LogLevel::kDebug) Log(LogLevel::kDebug, fmt::format(f, std::forward<Args>(args)...));
}
template <typename... Args>
void LogInfo(fmt::format_string<Args...> f, Args&&... args) {
  if (GetLogThreshold() <= LogLevel::kInfo) Log(LogLevel::kInfo, fmt::format(f, std::forward<Args>(args)...));
}
template <typename... Args>
void LogWarning(fmt::format_string<Args...> f, Args&&... args) {
  Log(LogLevel::kWarning, fmt::format(f, std::forward<Args>(args)...));
}
template <typename... Args>
void LogError(fmt::format_string<Args...> f, Args&&... args) {
  Log(LogLevel::kError, fmt::format(f, std::forward<Args>(args)...));
}

}  // namespace hopper
