# facerelay::server — the daemon facerelayd: Asio sockets, spdlog, the rig registry,
# ingest and fan-out. Everything but main() is in the library, so tests run the real
# server in-process on loopback.
find_package(Boost REQUIRED COMPONENTS program_options)
find_package(spdlog REQUIRED)

add_library(facerelay_server
  actor_neutrals.cpp
  actor_store.cpp
  bad_input.cpp
  control.cpp
  control_access.cpp
  control_cluster.cpp
  core_remap_stage.cpp
  daemon.cpp
  frame_buffer_pool.cpp
  frame_credits.cpp
  http_endpoint.cpp
  http_session.cpp
  ingest.cpp
  live_link_face_listener.cpp
  marker_forwarder.cpp
  metrics.cpp
  natnet_client.cpp
  natnet_mapping.cpp
  options.cpp
  protobuf_log.cpp
  rate_limiter.cpp
  registry_store.cpp
  registry_writer.cpp
  remap_stage.cpp
  rig_channel.cpp
  rig_file_access.cpp
  rig_mailbox.cpp
  rig_mesh_reply.cpp
  rig_file_reply.cpp
  rig_registry.cpp
  session.cpp
  shared_rigs.cpp
  static_files.cpp
  tcp_session.cpp
  upload_prefix.cpp
  websocket_origin.cpp
  websocket_session.cpp
)
add_library(facerelay::server ALIAS facerelay_server)
if(FACERELAY_HAS_NATS)
  target_sources(facerelay_server PRIVATE nats_bus.cpp nats_connection.cpp nats_publisher.cpp
    nats_kv.cpp cluster_lease.cpp cluster_registry.cpp cluster_node.cpp remote_source.cpp)
endif()
# Nettle (Debian's nettle-dev) for the SHA-256 that tells rig files apart (shared_rigs).
find_path(NETTLE_INCLUDE_DIR nettle/sha2.h REQUIRED)
find_library(NETTLE_LIBRARY nettle REQUIRED)
target_include_directories(facerelay_server PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(facerelay_server PRIVATE ${NETTLE_INCLUDE_DIR})
target_link_libraries(facerelay_server
  PUBLIC facerelay::core facerelay::proto Boost::headers Boost::program_options spdlog::spdlog Threads::Threads
    facerelay::nats
  PRIVATE nlohmann_json::nlohmann_json facerelay::warnings ${NETTLE_LIBRARY})

add_executable(facerelayd main.cpp)
target_link_libraries(facerelayd PRIVATE facerelay::server facerelay::warnings)
