#pragma once
// A process's CPU time from Linux's /proc/PID/stat (proc(5)): the user and system clock
// ticks it has used, read before and after a run to give its CPU share over the run.

#include <cstdint>
#include <optional>
#include <string_view>

namespace facerelay::load {

/// CPU time a process has used, in clock ticks (sysconf(_SC_CLK_TCK) per second).
struct ProcessCpu {
  std::uint64_t user_ticks = 0;    ///< utime, field 14 of /proc/PID/stat
  std::uint64_t system_ticks = 0;  ///< stime, field 15
  std::uint64_t total() const { return user_ticks + system_ticks; }
};

/// Parses the text of /proc/PID/stat: "PID (COMM) STATE PPID ...". COMM may hold spaces
/// and parentheses, so fields are counted from the last ')'.
/// \return empty when the text has no ')' or fewer than 15 fields, or utime or stime is
///         not a number.
std::optional<ProcessCpu> parse_proc_stat(std::string_view text);

/// Reads /proc/PID/stat (`pid` 0: this process, /proc/self/stat).
/// \return empty when it cannot be read (no such process) or parsed.
std::optional<ProcessCpu> read_process_cpu(int pid);

/// CPU share between two readings `seconds` apart, in percent of one core (200 is two
/// cores busy); 0 for a non-positive time or tick rate, or a reading that went back.
double cpu_percent(const ProcessCpu& before, const ProcessCpu& after, double seconds,
                   long ticks_per_second);

/// The 1-minute load average, the first field of /proc/loadavg ("0.52 0.58 0.59 1/467
/// 12345"): how busy the shared machine was around a run.
/// \return empty when the text does not start with a number.
std::optional<double> parse_load_average(std::string_view text);

/// Reads /proc/loadavg. \return empty when it cannot be read or parsed.
std::optional<double> read_load_average();

/// sysconf(_SC_CLK_TCK): clock ticks per second (100 on Linux); 100 when unknown.
long clock_ticks_per_second();

}  // namespace facerelay::load
