# The v1 API as a library: the generated messages (proto/) and the conversions between them
# and the core types, one table per enum. Only server/ and clients/ link it.
add_library(regolith_api STATIC src/Conversions.cpp src/Telemetry.cpp)
target_include_directories(regolith_api PUBLIC include)
target_link_libraries(regolith_api
  PUBLIC regolith_proto regolith_telemetry regolith_classifier regolith_mapping regolith_planner
  PRIVATE absl::strings absl::str_format)
regolith_target(regolith_api)
