#pragma once
// The headers every test of the daemon and its clients parses, precompiled once for them
// all (tests/CMakeLists.txt, facerelay_add_test): GoogleTest, Asio, Beast, spdlog, the
// JSON library and the protocol's messages. Only a build-time shortcut: each test still
// includes what it uses.

#include <utility>  // before Asio: its awaitable.hpp uses std::exchange

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>
#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "proto/facerelay.pb.h"
