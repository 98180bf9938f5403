find_package(GTest REQUIRED)
include(GoogleTest)

# Shared test helpers: where the shipped data lives, small meshes built in code.
add_library(facerelay_test_support INTERFACE)
add_library(facerelay::test_support ALIAS facerelay_test_support)
target_include_directories(facerelay_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(facerelay_test_support INTERFACE
  FACERELAY_DATA_DIR="${FACERELAY_DATA_DIR}")
target_link_libraries(facerelay_test_support INTERFACE GTest::gtest GTest::gtest_main)

# facerelay_add_test(NAME SOURCE [LIBS...]): one GoogleTest executable per module, its
# tests registered with CTest one by one.
function(facerelay_add_test name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE facerelay::core facerelay::test_support
    facerelay::warnings ${ARGN})
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS "${name}")
endfunction()

facerelay_add_test(take_test core/take_test.cpp)
facerelay_add_test(c3d_test core/c3d_test.cpp)
facerelay_add_test(trc_test core/trc_test.cpp)
facerelay_add_test(live_link_csv_test core/live_link_csv_test.cpp)
facerelay_add_test(obj_test core/obj_test.cpp)
facerelay_add_test(ply_test core/ply_test.cpp)
facerelay_add_test(marker_layout_test core/marker_layout_test.cpp)
facerelay_add_test(mesh_topology_test core/mesh_topology_test.cpp)
facerelay_add_test(surface_preparation_test core/surface_preparation_test.cpp)
facerelay_add_test(face_kit_test core/face_kit_test.cpp)
facerelay_add_test(spherical_parameterization_test core/spherical_parameterization_test.cpp)
facerelay_add_test(spherical_barycentric_test core/spherical_barycentric_test.cpp)
facerelay_add_test(transition_band_test core/transition_band_test.cpp)
facerelay_add_test(wire_test proto/wire_test.cpp facerelay::proto)
facerelay_add_test(head_stabilization_test core/head_stabilization_test.cpp)
facerelay_add_test(gap_fill_test core/gap_fill_test.cpp)
facerelay_add_test(local_frame_retarget_test core/local_frame_retarget_test.cpp)
facerelay_add_test(lip_line_test core/lip_line_test.cpp)
facerelay_add_test(weight_matrix_test core/weight_matrix_test.cpp)
facerelay_add_test(server_options_test server/options_test.cpp facerelay::server)
facerelay_add_test(server_daemon_test server/daemon_test.cpp facerelay::server)
facerelay_add_test(server_core_remap_stage_test server/core_remap_stage_test.cpp facerelay::server)
facerelay_add_test(baseline_weights_test core/baseline_weights_test.cpp)
facerelay_add_test(accuracy_test core/accuracy_test.cpp)
facerelay_add_test(evaluation_test core/evaluation_test.cpp)
facerelay_add_test(rig_builder_test core/rig_builder_test.cpp)
facerelay_add_test(rig_file_test core/rig_file_test.cpp)
facerelay_add_test(remapper_test core/remapper_test.cpp)
facerelay_add_test(render_test clients/render_test.cpp facerelay::render)

# Google Benchmark programs (tests/bench/), run by hand: not part of the test suite.
if(FACERELAY_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(sphere_bench bench/sphere_bench.cpp)
  target_link_libraries(sphere_bench PRIVATE facerelay::core facerelay::test_support benchmark::benchmark facerelay::warnings)
endif()
