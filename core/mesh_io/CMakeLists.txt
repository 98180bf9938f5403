# facerelay::mesh_io — mesh files beyond core's own readers: any format Assimp reads in
# (mesh_import), the rig's rest mesh out as binary glTF (rig_gltf, glb). Assimp stays
# private: no header of this library or of core includes it.
add_library(facerelay_mesh_io glb.cpp rig_gltf.cpp mesh_import.cpp)
add_library(facerelay::mesh_io ALIAS facerelay_mesh_io)
target_include_directories(facerelay_mesh_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(facerelay_mesh_io
  PUBLIC facerelay::core
  PRIVATE assimp::assimp nlohmann_json::nlohmann_json facerelay::warnings)
