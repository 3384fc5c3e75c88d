# The browser ground station (`regolith view`): an HTTP gateway (cpp-httplib, libcpp-httplib-dev)
# that serves the page bundled from web/ and speaks regolith.v1 to a server.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

add_library(regolith_view STATIC src/GroundStation.cpp src/JsonBridge.cpp src/LiveFeed.cpp)
target_include_directories(regolith_view PUBLIC include)
target_link_libraries(regolith_view
  PUBLIC regolith_clients
  PRIVATE PkgConfig::HTTPLIB absl::strings nlohmann_json::nlohmann_json)
regolith_target(regolith_view)
