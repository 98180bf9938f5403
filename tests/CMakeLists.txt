find_package(GTest REQUIRED)
include(GoogleTest)

# Shared test helpers: where the shipped data lives, small meshes built in code.
add_library(facerelay_test_support INTERFACE)
add_library(facerelay::test_support ALIAS facerelay_test_support)
target_include_directories(facerelay_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(facerelay_test_support INTERFACE
  FACERELAY_DATA_DIR="${FACERELAY_DATA_DIR}")
target_link_libraries(facerelay_test_support INTERFACE GTest::gtest GTest::gtest_main)

# Test code is compiled at -O1 where the build type optimizes (the libraries it tests keep
# the build type's level): a fifth less compile time, and no test depends on the speed of
# its own code.
set(FACERELAY_TEST_OPTIMIZATION $<$<CONFIG:Release,RelWithDebInfo,MinSizeRel>:-O1>)

# The tests of the daemon (those that link facerelay::server) reuse one precompiled header
# of GoogleTest, Asio, Beast, spdlog, JSON and the protocol (asio_test_pch.h), made by this
# object library with the same flags.
add_library(facerelay_test_pch OBJECT asio_test_pch.cpp)
target_link_libraries(facerelay_test_pch PRIVATE facerelay::core facerelay::test_support
  facerelay::warnings facerelay::server nlohmann_json::nlohmann_json)
target_compile_options(facerelay_test_pch PRIVATE ${FACERELAY_TEST_OPTIMIZATION})
target_precompile_headers(facerelay_test_pch PRIVATE asio_test_pch.h)

# facerelay_add_test(NAME SOURCE [LIBS...]): one GoogleTest executable per module, its
# tests registered with CTest one by one.
function(facerelay_add_test name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE facerelay::core facerelay::test_support
    facerelay::warnings ${ARGN})
  target_compile_options(${name} PRIVATE ${FACERELAY_TEST_OPTIMIZATION})
  if("facerelay::server" IN_LIST ARGN)
    target_link_libraries(${name} PRIVATE nlohmann_json::nlohmann_json)
    target_precompile_headers(${name} REUSE_FROM facerelay_test_pch)
  endif()
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS "${name}")
endfunction()

facerelay_add_test(units_test core/units_test.cpp)
facerelay_add_test(take_test core/take_test.cpp)
facerelay_add_test(c3d_test core/c3d_test.cpp)
facerelay_add_test(trc_test core/trc_test.cpp)
facerelay_add_test(live_link_csv_test core/live_link_csv_test.cpp)
facerelay_add_test(obj_test core/obj_test.cpp)
facerelay_add_test(drawable_mesh_test core/drawable_mesh_test.cpp)
facerelay_add_test(ply_test core/ply_test.cpp)
facerelay_add_test(marker_layout_test core/marker_layout_test.cpp)
facerelay_add_test(mesh_topology_test core/mesh_topology_test.cpp)
facerelay_add_test(surface_preparation_test core/surface_preparation_test.cpp)
facerelay_add_test(retopology_test core/retopology_test.cpp)
facerelay_add_test(head_analysis_test core/head_analysis_test.cpp)
facerelay_add_test(other_topology_test core/other_topology_test.cpp)
facerelay_add_test(surface_grid_test core/surface_grid_test.cpp)
facerelay_add_test(landmark_alignment_test core/landmark_alignment_test.cpp)
facerelay_add_test(layout_transfer_test core/layout_transfer_test.cpp)
facerelay_add_test(face_kit_test core/face_kit_test.cpp)
facerelay_add_test(curve_markers_test core/curve_markers_test.cpp)
facerelay_add_test(curve_drive_test core/curve_drive_test.cpp)
facerelay_add_test(spherical_parameterization_test core/spherical_parameterization_test.cpp)
facerelay_add_test(spherical_barycentric_test core/spherical_barycentric_test.cpp)
facerelay_add_test(transition_band_test core/transition_band_test.cpp)
facerelay_add_test(wire_test proto/wire_test.cpp facerelay::proto)
facerelay_add_test(live_link_face_packet_test proto/live_link_face_packet_test.cpp facerelay::proto)
facerelay_add_test(natnet_packet_test proto/natnet_packet_test.cpp facerelay::proto)
facerelay_add_test(wire_fuzz_regression_test proto/fuzz_regression_test.cpp facerelay::proto)
facerelay_add_test(head_stabilization_test core/head_stabilization_test.cpp)
facerelay_add_test(gap_fill_test core/gap_fill_test.cpp)
facerelay_add_test(one_euro_filter_test core/one_euro_filter_test.cpp)
facerelay_add_test(local_frame_retarget_test core/local_frame_retarget_test.cpp)
facerelay_add_test(lip_line_test core/lip_line_test.cpp)
facerelay_add_test(weight_matrix_test core/weight_matrix_test.cpp)
facerelay_add_test(server_options_test server/options_test.cpp facerelay::server)
facerelay_add_test(server_ingest_test server/ingest_test.cpp facerelay::server)
facerelay_add_test(server_daemon_test server/daemon_test.cpp facerelay::server)
facerelay_add_test(server_rig_channel_test server/rig_channel_test.cpp facerelay::server)
facerelay_add_test(server_hardening_test server/hardening_test.cpp facerelay::server)
facerelay_add_test(server_control_access_test server/control_access_test.cpp facerelay::server)
facerelay_add_test(server_websocket_test server/websocket_test.cpp facerelay::server)
facerelay_add_test(server_flow_control_test server/flow_control_test.cpp facerelay::server)
facerelay_add_test(server_marker_forwarder_test server/marker_forwarder_test.cpp facerelay::server)
facerelay_add_test(server_live_link_face_test server/live_link_face_test.cpp facerelay::server)
facerelay_add_test(server_static_files_test server/static_files_test.cpp facerelay::server)
facerelay_add_test(server_natnet_client_test server/natnet_client_test.cpp facerelay::server)
facerelay_add_test(server_protobuf_log_test server/protobuf_log_test.cpp facerelay::server)
facerelay_add_test(nats_subjects_test proto/nats_subjects_test.cpp facerelay::proto)
# NATS (README "NATS"): Debian's nats-server started by the tests on loopback
# (tests/nats_server.h); built with libnats only, skipped when nats-server is missing.
find_program(FACERELAY_NATS_SERVER_EXE nats-server)
set(FACERELAY_NATS_SERVER_PATH "")
if(FACERELAY_NATS_SERVER_EXE)
  set(FACERELAY_NATS_SERVER_PATH "${FACERELAY_NATS_SERVER_EXE}")
endif()
if(FACERELAY_HAS_NATS)
  facerelay_add_test(server_nats_bus_test server/nats_bus_test.cpp facerelay::server
    facerelay::client)
  # The cluster's leases, shared state and remote sources (server/cluster_*.h), in the
  # same executable.
  target_sources(server_nats_bus_test PRIVATE server/cluster_test.cpp)
  target_compile_definitions(server_nats_bus_test PRIVATE
    FACERELAY_NATS_SERVER="${FACERELAY_NATS_SERVER_PATH}")
endif()
# Node's own WebSocket client against facerelayd (an implementation this project did not
# write); skipped (77) when this Node has no global WebSocket, absent without node.
find_program(FACERELAY_NODE node)
if(FACERELAY_NODE)
  add_test(NAME server_websocket_node_test
    COMMAND ${FACERELAY_NODE} --experimental-websocket
      ${CMAKE_CURRENT_SOURCE_DIR}/server/websocket_node_test.mjs $<TARGET_FILE:facerelayd>)
  set_tests_properties(server_websocket_node_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 60
    LABELS server_websocket_node_test)
endif()
facerelay_add_test(server_core_remap_stage_test server/core_remap_stage_test.cpp facerelay::server)
facerelay_add_test(server_registry_store_test server/registry_store_test.cpp facerelay::server)
facerelay_add_test(baseline_weights_test core/baseline_weights_test.cpp)
facerelay_add_test(accuracy_test core/accuracy_test.cpp)
facerelay_add_test(evaluation_test core/evaluation_test.cpp)
facerelay_add_test(rig_builder_test core/rig_builder_test.cpp)
facerelay_add_test(atomic_file_test core/atomic_file_test.cpp)
facerelay_add_test(rig_file_test core/rig_file_test.cpp)
facerelay_add_test(vertex_cache_test core/vertex_cache_test.cpp)
facerelay_add_test(remapper_test core/remapper_test.cpp)
facerelay_add_test(key_mesh_test core/key_mesh_test.cpp)
facerelay_add_test(example_correction_test core/example_correction_test.cpp)
facerelay_add_test(example_correction_cv_test core/example_correction_cv_test.cpp)
facerelay_add_test(render_test clients/render_test.cpp facerelay::render)
facerelay_add_test(rig_cli_test clients/rig_cli_test.cpp nlohmann_json::nlohmann_json)
target_compile_definitions(rig_cli_test PRIVATE FACERELAY_RIG_EXE="$<TARGET_FILE:facerelay-rig>")
add_dependencies(rig_cli_test facerelay-rig)
facerelay_add_test(rig_place_cli_test clients/rig_place_cli_test.cpp nlohmann_json::nlohmann_json)
target_compile_definitions(rig_place_cli_test PRIVATE
  FACERELAY_RIG_EXE="$<TARGET_FILE:facerelay-rig>" FACERELAY_KIT_EXE="$<TARGET_FILE:facerelay-kit>")
add_dependencies(rig_place_cli_test facerelay-rig facerelay-kit)
facerelay_add_test(rig_mesh_cli_test clients/rig_mesh_cli_test.cpp facerelay::mesh_io)
target_compile_definitions(rig_mesh_cli_test PRIVATE FACERELAY_RIG_EXE="$<TARGET_FILE:facerelay-rig>")
add_dependencies(rig_mesh_cli_test facerelay-rig)
facerelay_add_test(client_test clients/client_test.cpp facerelay::client facerelay::server)
facerelay_add_test(client_control_token_test clients/control_token_test.cpp facerelay::client
  facerelay::server)
target_compile_definitions(client_control_token_test PRIVATE
  FACERELAY_REPLAY_EXE="$<TARGET_FILE:facerelay-replay>" FACERELAY_SUB_EXE="$<TARGET_FILE:facerelay-sub>")
add_dependencies(client_control_token_test facerelay-replay facerelay-sub)
facerelay_add_test(server_rig_mesh_test server/rig_mesh_test.cpp facerelay::client facerelay::server)
target_compile_definitions(server_rig_mesh_test PRIVATE FACERELAY_SUB_EXE="$<TARGET_FILE:facerelay-sub>")
add_dependencies(server_rig_mesh_test facerelay-sub)
facerelay_add_test(load_stats_test clients/load_stats_test.cpp facerelay::load)
# Mesh files through Assimp and the rig's mesh out as glTF (core/mesh_io/); the tests write
# their own FBX and PLY files with Assimp's exporter and core's PLY writer.
facerelay_add_test(mesh_import_test mesh_io/mesh_import_test.cpp facerelay::mesh_io assimp::assimp)
facerelay_add_test(rig_gltf_test mesh_io/rig_gltf_test.cpp facerelay::mesh_io
  nlohmann_json::nlohmann_json)
# Khronos' glTF validator (npm gltf-validator, tests/gltf/, installed by scripts/setup.sh)
# on the GLB that facerelay-rig export writes of the ICT rig with parts, UVs and shapes;
# skipped (77) when the validator is not installed.
if(FACERELAY_NODE)
  add_test(NAME gltf_validator_test
    COMMAND ${FACERELAY_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/gltf/validate_export.mjs
      $<TARGET_FILE:facerelay-rig> ${FACERELAY_DATA_DIR}
      ${CMAKE_CURRENT_BINARY_DIR}/gltf_validator_test)
  set_tests_properties(gltf_validator_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300
    LABELS gltf_validator_test)
endif()
add_subdirectory(integration)
add_subdirectory(fuzz)
add_subdirectory(viewer)
add_subdirectory(docker)

# Google Benchmark programs (tests/bench/), run by hand: not part of the test suite.
if(FACERELAY_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(sphere_bench bench/sphere_bench.cpp)
  target_link_libraries(sphere_bench PRIVATE facerelay::core facerelay::test_support benchmark::benchmark facerelay::warnings)
  add_executable(apply_bench bench/apply_bench.cpp)
  target_link_libraries(apply_bench PRIVATE facerelay::core facerelay::test_support benchmark::benchmark facerelay::warnings)
  add_executable(correction_bench bench/correction_bench.cpp)
  target_link_libraries(correction_bench PRIVATE facerelay::core facerelay::test_support benchmark::benchmark facerelay::warnings)
  add_executable(build_bench bench/build_bench.cpp)
  target_link_libraries(build_bench PRIVATE facerelay::core facerelay::test_support benchmark::benchmark facerelay::warnings)
  add_executable(frame_path_bench bench/frame_path_bench.cpp)
  target_link_libraries(frame_path_bench PRIVATE facerelay::server facerelay::test_support benchmark::benchmark facerelay::warnings)
endif()
