// The driver of a fuzz target without libFuzzer (any compiler): runs the target's
// LLVMFuzzerTestOneInput on every file given (or every file of every folder given) and,
// with --mutations N, on N variants of each made by a fixed pseudo-random sequence
// (truncations, flipped, inserted and erased bytes, a repeated span), the same variants on
// every run. The test suite runs each target so over its seed corpus (tests/fuzz/
// CMakeLists.txt); a crash, an escaping exception or a hang fails the test.
//   fuzz_<target>_replay [--mutations N] PATH...

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void run(const std::string& input) {
  LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(input.data()), input.size());
}

/// xorshift64: the same variants on every run and machine.
class Random {
 public:
  std::uint64_t next() {
    state_ ^= state_ << 13;
    state_ ^= state_ >> 7;
    state_ ^= state_ << 17;
    return state_;
  }
  std::size_t below(std::size_t n) { return n == 0 ? 0 : static_cast<std::size_t>(next() % n); }

 private:
  std::uint64_t state_ = 0x9e3779b97f4a7c15ull;
};

std::string mutated(const std::string& seed, Random& random) {
  std::string s = seed;
  const std::size_t edits = 1 + random.below(8);
  for (std::size_t e = 0; e < edits; ++e) {
    switch (random.below(5)) {
      case 0:
        s.resize(random.below(s.size() + 1));
        break;
      case 1:
        if (!s.empty()) s[random.below(s.size())] ^= static_cast<char>(1u << random.below(8));
        break;
      case 2:
        s.insert(s.begin() + static_cast<std::ptrdiff_t>(random.below(s.size() + 1)),
                 static_cast<char>(random.next()));
        break;
      case 3:
        if (!s.empty()) s.erase(random.below(s.size()), 1 + random.below(16));
        break;
      default:
        if (!s.empty()) {
          const std::size_t at = random.below(s.size());
          s.insert(random.below(s.size() + 1), s.substr(at, 1 + random.below(64)));
        }
        break;
    }
  }
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  std::size_t mutations = 0;
  std::vector<std::filesystem::path> files;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--mutations" && i + 1 < argc) {
      mutations = std::strtoull(argv[++i], nullptr, 10);
    } else if (std::filesystem::is_directory(arg)) {
      for (const auto& entry : std::filesystem::directory_iterator(arg)) {
        if (entry.is_regular_file()) files.push_back(entry.path());
      }
    } else if (std::filesystem::is_regular_file(arg)) {
      files.emplace_back(arg);
    } else {
      std::cerr << "replay: no file or folder " << arg << "\n";
      return 2;
    }
  }
  if (files.empty()) {
    std::cerr << "replay: no input (usage: [--mutations N] PATH...)\n";
    return 2;
  }
  std::sort(files.begin(), files.end());
  Random random;
  std::size_t inputs = 0;
  for (const auto& path : files) {
    const std::string seed = read_file(path);
    run(seed);
    ++inputs;
    for (std::size_t m = 0; m < mutations; ++m, ++inputs) run(mutated(seed, random));
  }
  std::cout << "replay: " << inputs << " inputs from " << files.size() << " seeds, no crash\n";
  return 0;
}
