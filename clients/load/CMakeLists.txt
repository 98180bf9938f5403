# facerelay-load: drives a running facerelayd (UDP sources, TCP subscribers) and measures
# it against the floor of plain loopback TCP in the same run. The library holds the
# option parser, the statistics and the two kinds of run, so the tests use them too.
add_library(facerelay_load
  load_options.cpp
  latency_summary.cpp
  proc_stat.cpp
  daemon_metrics.cpp
  run_tally.cpp
  loopback_floor.cpp
  daemon_load.cpp
  apply_timing.cpp
)
add_library(facerelay::load ALIAS facerelay_load)
target_include_directories(facerelay_load PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(facerelay_load
  PUBLIC facerelay::client facerelay::cli facerelay::core Threads::Threads
  PRIVATE facerelay::warnings)

add_executable(facerelay-load facerelay_load.cpp)
target_link_libraries(facerelay-load PRIVATE facerelay::load facerelay::client facerelay::cli
  facerelay::core nlohmann_json::nlohmann_json facerelay::warnings)
target_compile_definitions(facerelay-load PRIVATE FACERELAY_DATA_DIR="${FACERELAY_DATA_DIR}")
# Beside the other tools: build/clients/facerelay-load.
set_target_properties(facerelay-load PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/clients)
