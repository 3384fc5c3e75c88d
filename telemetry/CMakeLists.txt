# The bottom layer: recordings, the telemetry channel layout, multi-rate alignment, windows and
# CSV logs. Depends on Eigen and Abseil only; classifier, sim, server and clients build on it.
add_library(regolith_telemetry STATIC
  src/ChannelLayout.cpp
  src/CsvTable.cpp
  src/LabelledCsv.cpp
  src/Recording.cpp
  src/StreamAligner.cpp
  src/Windowing.cpp)
target_include_directories(regolith_telemetry PUBLIC include)
target_link_libraries(regolith_telemetry
  PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings)
regolith_target(regolith_telemetry)
