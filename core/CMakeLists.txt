# facerelay::core — geometry, the method's steps, the per-frame kernel, file formats.
# Depends on Eigen and the standard library; tinyobjloader and nlohmann_json are used
# privately by the OBJ and layout readers.
add_library(facerelay_core
  units.cpp
  take.cpp
  c3d.cpp
  c3d_writer.cpp
  trc.cpp
  live_link_csv.cpp
  obj.cpp
  ply.cpp
  marker_layout.cpp
  mesh_topology.cpp
  retopology.cpp
  visibility.cpp
  edge_distance.cpp
  head_analysis.cpp
  head_rig_options.cpp
  surface_grid.cpp
  face_landmarks.cpp
  landmark_alignment.cpp
  nonrigid_fit.cpp
  layout_transfer.cpp
  surface_preparation.cpp
  face_model.cpp
  face_kit.cpp
  curve_markers.cpp
  spherical_parameterization.cpp
  spherical_barycentric.cpp
  transition_band.cpp
  head_stabilization.cpp
  gap_fill.cpp
  local_frame_retarget.cpp
  lip_line.cpp
  weight_matrix.cpp
  weight_kernels.cpp
  baseline_weights.cpp
  accuracy.cpp
  evaluation.cpp
  rig_builder.cpp
  key_mesh.cpp
  atomic_file.cpp crc32.cpp drawable_mesh.cpp rig.cpp rig_file.cpp rig_kernel.cpp compiled_rig.cpp remapper.cpp
  vertex_cache.cpp
  cpu_features.cpp example_correction.cpp example_correction_cv.cpp example_shapes.cpp
  curve_drive.cpp one_euro_filter.cpp signal_lag.cpp filter_effect.cpp
)
add_library(facerelay::core ALIAS facerelay_core)
target_include_directories(facerelay_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(facerelay_core
  PUBLIC Eigen3::Eigen
  PRIVATE tinyobjloader::tinyobjloader_double nlohmann_json::nlohmann_json facerelay::warnings)

# facerelay::mesh_io: mesh files beyond core's own readers (Assimp, kept private).
add_subdirectory(mesh_io)
