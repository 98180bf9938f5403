# Fuzz targets, one per decoder of outside bytes (fuzz_<target>.cpp, each one
# LLVMFuzzerTestOneInput; the two vertex_<encoding> targets are fuzz_vertex.cpp compiled
# once per encoding), and fuzz_seeds, which writes their seed corpus from data/.
#
# Two ways to link a target:
# - FACERELAY_BUILD_FUZZERS=ON (scripts/fuzz.sh, clang, build-fuzz/): fuzz_<target>,
#   linked with libFuzzer; the whole build is compiled with -fsanitize=fuzzer-no-link,
#   address and undefined by the script's CMAKE_CXX_FLAGS, so coverage reaches into the
#   libraries.
# - otherwise (the normal g++ build): fuzz_<target>_replay, linked with replay_main.cpp,
#   and a CTest test per target (fuzz_replay_<target>) that replays the seed corpus and
#   fixed variants of it (200 per seed), so a decoder that crashes, throws an undocumented
#   exception or hangs on them fails ctest, in 0.1 to 5 s per target.
# The second is the test command's smoke. Why not libFuzzer itself there: it needs a
# second, clang-instrumented build of core, proto, server and the client library, about
# as long as the normal build (over 10 minutes on two cores), and the test command must
# stay under 20 minutes (it takes about 13). The replay costs 14 small executables and
# about 20 s; under scripts/sanitize.sh it runs with AddressSanitizer and UBSan too.
# `FACERELAY_FUZZ_SECONDS=3 bash scripts/test.sh` adds the real libFuzzer smoke.

# target name = the library it needs.
set(FACERELAY_FUZZ_TARGETS
  "envelope_framing=facerelay::server"
  "udp_reassembly=facerelay::proto"
  "ingest_datagram=facerelay::server"
  "marker_frame=facerelay::proto"
  "vertex_float32=facerelay::client"
  "vertex_delta_int16=facerelay::client"
  "c3d=facerelay::core"
  "trc=facerelay::core"
  "live_link_csv=facerelay::core"
  "live_link_face=facerelay::proto"
  "obj=facerelay::core"
  "ply=facerelay::core"
  "marker_layout=facerelay::core"
  "rig_file=facerelay::core"
  "natnet_packet=facerelay::proto"
)

set(FACERELAY_FUZZ_CORPUS "${CMAKE_CURRENT_BINARY_DIR}/corpus")
add_executable(fuzz_seeds fuzz_seeds.cpp)
target_link_libraries(fuzz_seeds PRIVATE facerelay::core facerelay::proto facerelay::warnings)
target_compile_definitions(fuzz_seeds PRIVATE FACERELAY_DATA_DIR="${FACERELAY_DATA_DIR}")

if(FACERELAY_BUILD_FUZZERS)
  add_custom_target(fuzzers)
  add_dependencies(fuzzers fuzz_seeds)
else()
  add_library(facerelay_fuzz_replay STATIC replay_main.cpp)
  target_link_libraries(facerelay_fuzz_replay PRIVATE facerelay::warnings)
  add_test(NAME fuzz_seeds COMMAND fuzz_seeds "${FACERELAY_FUZZ_CORPUS}")
  set_tests_properties(fuzz_seeds PROPERTIES FIXTURES_SETUP fuzz_corpus LABELS fuzz_seeds)
endif()

# The encoding a vertex_<encoding> target decodes.
set(FACERELAY_FUZZ_VERTEX_float32 VERTEX_ENCODING_FLOAT32)
set(FACERELAY_FUZZ_VERTEX_delta_int16 VERTEX_ENCODING_DELTA_INT16)

foreach(entry IN LISTS FACERELAY_FUZZ_TARGETS)
  string(REPLACE "=" ";" parts "${entry}")
  list(GET parts 0 name)
  list(GET parts 1 library)
  set(source fuzz_${name}.cpp)
  set(definitions "")
  if(name MATCHES "^vertex_(.+)$")
    set(source fuzz_vertex.cpp)
    set(definitions FACERELAY_FUZZ_VERTEX_ENCODING=${FACERELAY_FUZZ_VERTEX_${CMAKE_MATCH_1}})
  endif()
  if(FACERELAY_BUILD_FUZZERS)
    add_executable(fuzz_${name} ${source})
    target_compile_definitions(fuzz_${name} PRIVATE ${definitions})
    target_link_libraries(fuzz_${name} PRIVATE ${library} facerelay::warnings)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    add_dependencies(fuzzers fuzz_${name})
  else()
    add_executable(fuzz_${name}_replay ${source})
    target_compile_definitions(fuzz_${name}_replay PRIVATE ${definitions})
    target_link_libraries(fuzz_${name}_replay PRIVATE ${library} facerelay_fuzz_replay
      facerelay::warnings)
    # The rig target writes and parses a 2 MB file per input: fewer variants.
    set(mutations 200)
    if(name STREQUAL "rig_file")
      set(mutations 40)
    endif()
    add_test(NAME fuzz_replay_${name}
      COMMAND fuzz_${name}_replay --mutations ${mutations} "${FACERELAY_FUZZ_CORPUS}/${name}")
    set_tests_properties(fuzz_replay_${name} PROPERTIES
      FIXTURES_REQUIRED fuzz_corpus LABELS fuzz_${name}_replay TIMEOUT 300)
  endif()
endforeach()
