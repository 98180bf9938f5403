# Integration tests with real processes: facerelayd, facerelay-rig, facerelay-kit,
# facerelay-replay and facerelay-sub, found through their build paths.
facerelay_add_test(replay_integration_test replay_test.cpp facerelay::client facerelay::render
  nlohmann_json::nlohmann_json)
target_compile_definitions(replay_integration_test PRIVATE
  FACERELAYD_EXE="$<TARGET_FILE:facerelayd>"
  FACERELAY_RIG_EXE="$<TARGET_FILE:facerelay-rig>"
  FACERELAY_KIT_EXE="$<TARGET_FILE:facerelay-kit>"
  FACERELAY_REPLAY_EXE="$<TARGET_FILE:facerelay-replay>"
  FACERELAY_SUB_EXE="$<TARGET_FILE:facerelay-sub>")
add_dependencies(replay_integration_test facerelayd facerelay-rig facerelay-kit facerelay-replay
  facerelay-sub)

# Live Link Face: facerelay-replay --live-link-face into facerelayd's Live Link Face port.
facerelay_add_test(live_link_face_integration_test live_link_face_test.cpp facerelay::client
  nlohmann_json::nlohmann_json)
target_compile_definitions(live_link_face_integration_test PRIVATE
  FACERELAYD_EXE="$<TARGET_FILE:facerelayd>"
  FACERELAY_RIG_EXE="$<TARGET_FILE:facerelay-rig>"
  FACERELAY_KIT_EXE="$<TARGET_FILE:facerelay-kit>"
  FACERELAY_REPLAY_EXE="$<TARGET_FILE:facerelay-replay>"
  FACERELAY_SUB_EXE="$<TARGET_FILE:facerelay-sub>")
add_dependencies(live_link_face_integration_test facerelayd facerelay-rig facerelay-kit
  facerelay-replay facerelay-sub)
# OptiTrack NatNet end to end: facerelay-replay --natnet into facerelayd --natnet-server.
facerelay_add_test(natnet_integration_test natnet_test.cpp facerelay::client nlohmann_json::nlohmann_json)
target_compile_definitions(natnet_integration_test PRIVATE
  FACERELAYD_EXE="$<TARGET_FILE:facerelayd>"
  FACERELAY_RIG_EXE="$<TARGET_FILE:facerelay-rig>"
  FACERELAY_REPLAY_EXE="$<TARGET_FILE:facerelay-replay>"
  FACERELAY_SUB_EXE="$<TARGET_FILE:facerelay-sub>")
add_dependencies(natnet_integration_test facerelayd facerelay-rig facerelay-replay facerelay-sub)
# NATS end to end (README "NATS"): nats-server started by the test, facerelayd --nats, a
# TCP replay, subscribers over TCP and NATS, and two nodes of a cluster (--nats-node,
# JetStream); built with libnats only, skipped without nats-server.
if(FACERELAY_HAS_NATS)
  facerelay_add_test(nats_integration_test nats_test.cpp facerelay::client
    nlohmann_json::nlohmann_json facerelay::nats)
  target_compile_definitions(nats_integration_test PRIVATE
    FACERELAYD_EXE="$<TARGET_FILE:facerelayd>"
    FACERELAY_RIG_EXE="$<TARGET_FILE:facerelay-rig>"
    FACERELAY_KIT_EXE="$<TARGET_FILE:facerelay-kit>"
    FACERELAY_REPLAY_EXE="$<TARGET_FILE:facerelay-replay>"
    FACERELAY_SUB_EXE="$<TARGET_FILE:facerelay-sub>"
    FACERELAY_NATS_SERVER="${FACERELAY_NATS_SERVER_PATH}")
  add_dependencies(nats_integration_test facerelayd facerelay-rig facerelay-kit facerelay-replay
    facerelay-sub)
endif()
