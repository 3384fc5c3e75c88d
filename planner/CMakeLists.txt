add_library(regolith_planner STATIC
  src/CostField.cpp
  src/GridSearch.cpp
  src/RouteRefinement.cpp
  src/RoutePlanner.cpp)
target_include_directories(regolith_planner PUBLIC include)
target_link_libraries(regolith_planner
  PUBLIC regolith_mapping absl::status absl::statusor
  PRIVATE regolith_ompl absl::strings)
regolith_target(regolith_planner)
