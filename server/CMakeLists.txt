add_library(regolith_server STATIC
  src/Auth.cpp
  src/DataDirLock.cpp
  src/EventLog.cpp
  src/ExportHandlers.cpp
  src/FleetBoard.cpp
  src/FleetHandlers.cpp
  src/MapHandlers.cpp
  src/ModelHandlers.cpp
  src/ModelRegistry.cpp
  src/PlanningCache.cpp
  src/PlanningHandlers.cpp
  src/ServerConfig.cpp
  src/ServiceMetrics.cpp
  src/WindowBatcher.cpp
  src/YamlConfig.cpp
  src/TelemetryChecks.cpp
  src/TelemetrySession.cpp
  src/TelemetryStream.cpp
  src/TerrainAdvisorService.cpp)
target_include_directories(regolith_server PUBLIC include)
target_link_libraries(regolith_server
  PUBLIC regolith_api regolith_classifier regolith_mapping regolith_planner
         nlohmann_json::nlohmann_json CLI11::CLI11
  PRIVATE absl::strings absl::time yaml-cpp OpenSSL::Crypto regolith_version)
regolith_target(regolith_server)

add_executable(regolith-server src/main.cpp)
target_link_libraries(regolith-server PRIVATE regolith_server gRPC::grpc++_reflection CLI11::CLI11
                                              regolith_version)
regolith_target(regolith-server)
