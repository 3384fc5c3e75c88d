# The client library: gRPC client, server process control, reports, simulation and the demo.
# libcsv (libcsv-dev) quotes the CSV of `eval --predictions`.
find_library(LIBCSV csv REQUIRED)

add_library(regolith_clients STATIC
  src/Demo.cpp
  src/DemoSteps.cpp
  src/Duration.cpp
  src/EvalReport.cpp
  src/FleetDriver.cpp
  src/LoadTest.cpp
  src/MapDownload.cpp
  src/MapSelection.cpp
  src/StudyReport.cpp
  src/OfflineTools.cpp
  src/Predictions.cpp
  src/RegolithClient.cpp
  src/ReportPage.cpp
  src/RouteReport.cpp
  src/ServerProcess.cpp)
target_include_directories(regolith_clients PUBLIC include)
target_link_libraries(regolith_clients
  PUBLIC regolith_api regolith_proto_std regolith_classifier regolith_training_studies regolith_sim regolith_mapping regolith_planner nlohmann_json::nlohmann_json
  PRIVATE absl::strings absl::str_format ${LIBCSV})
target_compile_definitions(regolith_clients PRIVATE REGOLITH_WEB_DIR="${REGOLITH_WEB_DIR}")
add_dependencies(regolith_clients regolith_web)
regolith_target(regolith_clients)

add_executable(regolith src/main.cpp src/CliOutput.cpp src/Completion.cpp src/FleetCommands.cpp
                        src/MapCommands.cpp src/PlanCommand.cpp src/ResearchCommands.cpp
                        src/ResearchFlags.cpp
                        src/ResearchRuns.cpp src/FoldsEval.cpp src/ClusterRuns.cpp
                        src/ViewCommand.cpp)
target_link_libraries(regolith PRIVATE regolith_clients regolith_view CLI11::CLI11 absl::str_format yaml-cpp
                                       regolith_version)
regolith_target(regolith)
