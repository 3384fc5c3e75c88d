# Studies whose objective is training a terrain classifier (tune, tune --grid, fit): the only
# part of tuning/ that sees classifier/, through its training pipeline (Training.h).
add_library(regolith_training_studies STATIC
  src/ClusterStudies.cpp
  src/ClusterWire.cpp
  src/FinalFit.cpp
  src/Fit.cpp
  src/FitChoices.cpp
  src/TrainingStudy.cpp)
target_include_directories(regolith_training_studies PUBLIC include)
target_link_libraries(regolith_training_studies
  PUBLIC regolith_tuning regolith_classifier regolith_cluster nlohmann_json::nlohmann_json
  PRIVATE absl::strings absl::str_format yaml-cpp)
regolith_target(regolith_training_studies)
