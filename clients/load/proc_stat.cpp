#include "clients/load/proc_stat.h"

#include <unistd.h>

#include <charconv>
#include <fstream>
#include <iterator>
#include <string>

namespace facerelay::load {

std::optional<ProcessCpu> parse_proc_stat(std::string_view text) {
  const std::size_t close = text.rfind(')');
  if (close == std::string_view::npos) return std::nullopt;
  std::string_view rest = text.substr(close + 1);
  // Fields after the command: 3 (state), 4 (ppid), ..., 14 (utime), 15 (stime).
  int field = 2;
  std::optional<std::uint64_t> utime, stime;
  while (!rest.empty() && field < 15) {
    const std::size_t begin = rest.find_first_not_of(" \n");
    if (begin == std::string_view::npos) break;
    rest.remove_prefix(begin);
    const std::size_t end = std::min(rest.find_first_of(" \n"), rest.size());
    const std::string_view token = rest.substr(0, end);
    rest.remove_prefix(end);
    ++field;
    if (field == 14 || field == 15) {
      std::uint64_t value = 0;
      const auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
      if (ec != std::errc() || ptr != token.data() + token.size()) return std::nullopt;
      (field == 14 ? utime : stime) = value;
    }
  }
  if (!utime || !stime) return std::nullopt;
  return ProcessCpu{*utime, *stime};
}

std::optional<ProcessCpu> read_process_cpu(int pid) {
  const std::string path =
      pid == 0 ? std::string("/proc/self/stat") : "/proc/" + std::to_string(pid) + "/stat";
  std::ifstream in(path);
  if (!in) return std::nullopt;
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return parse_proc_stat(text);
}

double cpu_percent(const ProcessCpu& before, const ProcessCpu& after, double seconds,
                   long ticks_per_second) {
  if (!(seconds > 0.0) || ticks_per_second <= 0 || after.total() < before.total()) return 0.0;
  const double used_s =
      static_cast<double>(after.total() - before.total()) / static_cast<double>(ticks_per_second);
  return 100.0 * used_s / seconds;
}

std::optional<double> parse_load_average(std::string_view text) {
  const std::string_view first = text.substr(0, text.find_first_of(" \n"));
  double value = 0.0;
  const auto [ptr, ec] = std::from_chars(first.data(), first.data() + first.size(), value);
  if (first.empty() || ec != std::errc() || ptr != first.data() + first.size()) return std::nullopt;
  return value;
}

std::optional<double> read_load_average() {
  std::ifstream in("/proc/loadavg");
  if (!in) return std::nullopt;
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return parse_load_average(text);
}

long clock_ticks_per_second() {
  const long ticks = ::sysconf(_SC_CLK_TCK);
  return ticks > 0 ? ticks : 100;
}

}  // namespace facerelay::load
