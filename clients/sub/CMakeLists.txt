# facerelay-sub: a measuring subscriber (rate, sequence gaps, latency percentiles) that
# can also write what it receives as meshes or an FRVC vertex cache.
add_executable(facerelay-sub facerelay_sub.cpp)
target_link_libraries(facerelay-sub PRIVATE facerelay::client facerelay::cli facerelay::core
  nlohmann_json::nlohmann_json facerelay::warnings)
# Beside the other tools: build/clients/facerelay-sub.
set_target_properties(facerelay-sub PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/clients)
