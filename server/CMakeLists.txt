add_library(regolith_server STATIC
  src/Conversions.cpp
  src/TelemetrySession.cpp
  src/TerrainAdvisorService.cpp)
target_include_directories(regolith_server PUBLIC include)
target_link_libraries(regolith_server
  PUBLIC regolith_proto regolith_classifier regolith_mapping regolith_planner
  PRIVATE absl::strings)
regolith_target(regolith_server)

add_executable(regolith-server src/main.cpp)
target_link_libraries(regolith-server PRIVATE regolith_server gRPC::grpc++_reflection CLI11::CLI11)
regolith_target(regolith-server)
