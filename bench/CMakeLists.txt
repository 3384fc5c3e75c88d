find_package(benchmark REQUIRED)

add_executable(bench_core CoreBench.cpp)
target_link_libraries(bench_core PRIVATE regolith_classifier regolith_mapping regolith_planner benchmark::benchmark)
regolith_target(bench_core)

add_executable(bench_data DataBench.cpp)
target_link_libraries(bench_data PRIVATE regolith_classifier_data benchmark::benchmark)
regolith_target(bench_data)

add_executable(bench_planners PlannerBench.cpp)
target_link_libraries(bench_planners PRIVATE regolith_planner nlohmann_json::nlohmann_json)
regolith_target(bench_planners)

add_executable(bench_models ModelBench.cpp)
target_link_libraries(bench_models PRIVATE regolith_classifier benchmark::benchmark)
regolith_target(bench_models)

add_executable(bench_map MapBench.cpp)
target_link_libraries(bench_map PRIVATE regolith_mapping regolith_planner benchmark::benchmark)
regolith_target(bench_map)

add_executable(bench_routes RouteBench.cpp)
target_link_libraries(bench_routes PRIVATE regolith_planner regolith_mapping nlohmann_json::nlohmann_json)
regolith_target(bench_routes)
