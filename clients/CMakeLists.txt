# Command-line tools. They use facerelay::core and (later) the client library.
add_executable(facerelay-kit kit/facerelay_kit.cpp)
target_link_libraries(facerelay-kit PRIVATE facerelay::core facerelay::warnings)
target_compile_definitions(facerelay-kit PRIVATE FACERELAY_DATA_DIR="${FACERELAY_DATA_DIR}")
