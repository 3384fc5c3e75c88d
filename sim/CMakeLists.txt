add_library(regolith_sim STATIC
  src/Rover.cpp
  src/Site.cpp)
target_include_directories(regolith_sim PUBLIC include)
target_link_libraries(regolith_sim
  PUBLIC regolith_mapping regolith_telemetry
  PRIVATE absl::strings)
regolith_target(regolith_sim)
