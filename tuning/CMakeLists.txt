# Hyperparameter search (BOHB, Hyperband, random search): no LibTorch; the objective is given.
add_library(regolith_tuning STATIC
  src/Bohb.cpp
  src/Hyperband.cpp
  src/SearchSpace.cpp
  src/RunExecutor.cpp
  src/Study.cpp
  src/StudyFiles.cpp)
target_include_directories(regolith_tuning PUBLIC include)
target_link_libraries(regolith_tuning
  PUBLIC absl::status absl::statusor nlohmann_json::nlohmann_json
  PRIVATE absl::strings absl::str_format absl::time yaml-cpp Threads::Threads)
regolith_target(regolith_tuning)
add_subdirectory(studies)
