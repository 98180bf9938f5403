#pragma once
// Waits, bounded, until a condition holds: the tests' one way to wait for another thread
// or process.

#include <chrono>
#include <thread>

namespace facerelay::test {

/// Polls `condition` every 10 ms until it holds or `timeout` passes; one last look at the
/// end. \return whether it held.
template <class Condition>
bool eventually(Condition condition, std::chrono::milliseconds timeout = std::chrono::seconds(5)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (condition()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return condition();
}

}  // namespace facerelay::test
