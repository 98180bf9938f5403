# facerelay-replay: a recorded take streamed into facerelayd as a capture source.
add_executable(facerelay-replay facerelay_replay.cpp live_link_face_replay.cpp natnet_take_server.cpp
  playback_choices.cpp)
target_link_libraries(facerelay-replay PRIVATE facerelay::client facerelay::cli facerelay::core facerelay::proto facerelay::warnings)
target_compile_definitions(facerelay-replay PRIVATE FACERELAY_DATA_DIR="${FACERELAY_DATA_DIR}")
# Beside the other tools: build/clients/facerelay-replay.
set_target_properties(facerelay-replay PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/clients)
