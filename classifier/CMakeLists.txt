# Data handling without LibTorch: logs, alignment, windows, splits, metrics.
add_library(regolith_classifier_data STATIC
  src/Channels.cpp
  src/CsvTable.cpp
  src/Dataset.cpp
  src/DatasetLoader.cpp
  src/DatasetSpec.cpp
  src/LabelledCsv.cpp
  src/Metrics.cpp
  src/ModelSpec.cpp
  src/Normalizer.cpp
  src/Recording.cpp
  src/Split.cpp
  src/StreamAligner.cpp
  src/Uncertainty.cpp
  src/Windowing.cpp)
target_include_directories(regolith_classifier_data PUBLIC include)
target_link_libraries(regolith_classifier_data
  PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings
  PRIVATE yaml-cpp)
regolith_target(regolith_classifier_data)

# The networks (LibTorch behind a pimpl) and model bundles.
add_library(regolith_classifier STATIC
  src/ModelBundle.cpp
  src/TorchClassifier.cpp)
target_include_directories(regolith_classifier PUBLIC include)
target_link_libraries(regolith_classifier
  PUBLIC regolith_classifier_data
  PRIVATE ${TORCH_LIBRARIES} yaml-cpp)
target_include_directories(regolith_classifier SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
regolith_target(regolith_classifier)
