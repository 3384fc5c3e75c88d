find_package(GTest REQUIRED)
include(GoogleTest)

# One test executable per module; each links only what its module needs.
function(regolith_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  regolith_target(${name})
  if(REGOLITH_SANITIZE)
    # Leak suppressions for third-party code (see lsan.supp).
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 1200 ENVIRONMENT
      "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp")
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endif()
endfunction()

regolith_test(classifier_data_test
  SOURCES classifier/DataTest.cpp classifier/DatasetTest.cpp classifier/FastInferenceTest.cpp
          classifier/MetricsTest.cpp classifier/NoveltyTest.cpp
  LIBS regolith_classifier_data)
target_compile_definitions(classifier_data_test PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The native trainer against LibTorch's autograd and Adam (the one test file with torch headers).
regolith_test(native_training_test
  SOURCES classifier/NativeTrainingTest.cpp
  LIBS regolith_classifier_data ${TORCH_LIBRARIES})
target_include_directories(native_training_test SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
regolith_test(classifier_model_test
  SOURCES classifier/TerrainClassifierTest.cpp classifier/ProvenanceTest.cpp
          classifier/SpectrogramTest.cpp classifier/CrossValidationTest.cpp
  LIBS regolith_classifier yaml-cpp)
target_compile_definitions(classifier_model_test PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
regolith_test(mapping_test
  SOURCES mapping/DurableMapTest.cpp mapping/ExportTest.cpp mapping/GeoFrameTest.cpp
          mapping/GridTest.cpp mapping/NoveltyTest.cpp mapping/PriorMapTest.cpp
          mapping/TerrainMapTest.cpp
          mapping/SnapshotLibraryTest.cpp
          mapping/RehearsalExportTest.cpp
  LIBS regolith_mapping GDAL::GDAL regolith_octomap SQLite::SQLite3 nlohmann_json::nlohmann_json
       absl::strings)
regolith_test(planner_test
  SOURCES planner/PlannerTest.cpp planner/RouteStagesTest.cpp
  LIBS regolith_planner)
regolith_test(sim_test
  SOURCES sim/SimulatorTest.cpp
  LIBS regolith_sim)
regolith_test(e2e_test
  SOURCES e2e/EndToEndTest.cpp e2e/FleetTest.cpp e2e/SecurityTest.cpp e2e/CrashSafetyTest.cpp
          e2e/ScriptingTest.cpp e2e/RehearsalTest.cpp e2e/E2eSupport.cpp
  LIBS regolith_clients regolith_planner regolith_server SQLite::SQLite3)
target_compile_definitions(e2e_test PRIVATE REGOLITH_SERVER_BINARY="$<TARGET_FILE:regolith-server>"
                                            REGOLITH_CLI_BINARY="$<TARGET_FILE:regolith>"
                                            REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(e2e_test regolith-server regolith)
regolith_test(clients_test
  SOURCES clients/EvalReportTest.cpp clients/StudyReportTest.cpp clients/MapSelectionTest.cpp
          clients/DurationTest.cpp clients/RouteReportTest.cpp
  LIBS regolith_clients GDAL::GDAL)
regolith_test(tuning_test
  SOURCES tuning/TuningTest.cpp
  LIBS regolith_tuning absl::strings)
regolith_test(cluster_wire_test
  SOURCES cluster/ClusterWireTest.cpp
  LIBS regolith_training_studies regolith_clients)
regolith_test(reduced_precision_test
  SOURCES classifier/ReducedPrecisionTest.cpp
  LIBS regolith_clients)
target_compile_definitions(reduced_precision_test PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
regolith_test(training_studies_test
  SOURCES tuning/TrainingStudyTest.cpp
  LIBS regolith_training_studies regolith_clients)
target_compile_definitions(training_studies_test PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

find_program(DEBIAN_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)

# The study scripts' own analysis (standard library only).
if(DEBIAN_PYTHON3)
  add_test(NAME novelty_signals_script
    COMMAND ${DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/novelty_signals_test.py)
endif()

# Studies over MPI: real mpirun -np 3 on loopback against one process's outcome, a worker
# killed and one hung mid-study, mpirun stopped and resumed, cross-validation folds.
if(REGOLITH_HAVE_MPI AND DEBIAN_PYTHON3)
  add_test(NAME mpi_studies
    COMMAND ${DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/cluster/mpi_study_test.py
            --cli $<TARGET_FILE:regolith> --mpirun ${MPIEXEC_EXECUTABLE}
            --work ${CMAKE_CURRENT_BINARY_DIR}/mpi-work
            --grid ${PROJECT_SOURCE_DIR}/data/specs/paper-grid-small.yaml)
  set_tests_properties(mpi_studies PROPERTIES TIMEOUT 600)
endif()

# The adversarial suite: an independent Python client (grpcio, messages from the descriptor
# set) against a real server under a 2 GiB address-space cap. See tests/adversary/adversary.py.
if(DEBIAN_PYTHON3 AND NOT REGOLITH_SANITIZE)
  add_test(NAME adversary
    COMMAND ${DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/adversary/adversary.py
            --server $<TARGET_FILE:regolith-server> --cli $<TARGET_FILE:regolith>
            --descriptor ${REGOLITH_API_DESCRIPTOR}
            --work ${CMAKE_CURRENT_BINARY_DIR}/adversary-work
            --json ${CMAKE_CURRENT_BINARY_DIR}/adversary-results.json)
  set_tests_properties(adversary PROPERTIES TIMEOUT 900)
endif()

regolith_test(server_test
  SOURCES server/DataDirLockTest.cpp server/EventLogTest.cpp server/OnlineOfflineTest.cpp
          server/ServerConfigTest.cpp server/ServiceTest.cpp
  LIBS regolith_server regolith_sim)
regolith_test(api_test
  SOURCES api/ConversionsTest.cpp
  LIBS regolith_api)

regolith_test(telemetry_test
  SOURCES telemetry/ChannelLayoutTest.cpp telemetry/LabelledCsvTest.cpp
          telemetry/StreamAlignerTest.cpp telemetry/WindowingTest.cpp
  LIBS regolith_telemetry)

# The browser ground station: Playwright (web/node_modules, from scripts/setup.sh) drives
# Debian's chromium against `regolith view` and a real server. Serial: it measures the map's
# lag and the server's p99 with 50 rovers streaming, which other tests beside it would skew.
find_program(NODE_EXECUTABLE node REQUIRED)
add_test(NAME browser_ground_station
  COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/web/tests/ground_station.test.mjs
          --cli $<TARGET_FILE:regolith> --server $<TARGET_FILE:regolith-server>
          --work ${CMAKE_CURRENT_BINARY_DIR}/browser-work)
set_tests_properties(browser_ground_station PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
