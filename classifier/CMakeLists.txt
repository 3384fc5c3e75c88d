# Data handling without LibTorch: datasets, windows of recordings, splits, metrics, novelty.
add_library(regolith_classifier_data STATIC
  src/Bf16Product.cpp
  src/BlockTransformConv.cpp
  src/ChannelLevels.cpp
  src/ConvBlockTraining.cpp
  src/Dataset.cpp
  src/DatasetLoader.cpp
  src/DatasetSpec.cpp
  src/Densities.cpp
  src/Waveforms.cpp
  src/FastInference.cpp
  src/Int16Product.cpp
  src/Metrics.cpp
  src/LstmTraining.cpp
  src/ModelSpec.cpp
  src/NativeEigen.cpp
  src/NativeTrainer.cpp
  src/Normalizer.cpp
  src/Novelty.cpp
  src/NoveltyYaml.cpp
  src/PackedLstm.cpp
  src/PackedLstmInt16.cpp
  src/Provenance.cpp
  src/Split.cpp
  src/Uncertainty.cpp
  src/Windowing.cpp)
target_include_directories(regolith_classifier_data PUBLIC include)
target_link_libraries(regolith_classifier_data
  PUBLIC regolith_telemetry Eigen3::Eigen absl::status absl::statusor absl::strings
  PRIVATE yaml-cpp)
regolith_target(regolith_classifier_data)

# The fast inference kernels and the native trainer use the build machine's widest vectors; they are
# built from source on the machine that runs them. Eigen is namespaced apart in those files.
option(REGOLITH_NATIVE_KERNELS "Compile the fast inference kernels with -march=native" ON)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=native REGOLITH_HAS_MARCH_NATIVE)
if(REGOLITH_NATIVE_KERNELS AND REGOLITH_HAS_MARCH_NATIVE)
  set_source_files_properties(src/BlockTransformConv.cpp src/FastInference.cpp src/NativeEigen.cpp
    src/Int16Product.cpp src/PackedLstm.cpp src/PackedLstmInt16.cpp src/ConvBlockTraining.cpp
    src/LstmTraining.cpp src/NativeTrainer.cpp src/Bf16Product.cpp
    # On AVX-512 machines GCC 12 flags its own intrinsics' undefined pass-through operands
    # (_mm512_undefined_ps, in Eigen's transposes and tanh) as uninitialised reads, hundreds of
    # times: GCC bug 105593, a false positive.
    PROPERTIES COMPILE_OPTIONS "-march=native;-Wno-maybe-uninitialized;-Wno-uninitialized")
endif()

# The networks (LibTorch behind a pimpl), model bundles, and the training and evaluation
# pipelines over them (Training.h, Evaluation.h: no torch header in those files).
add_library(regolith_classifier STATIC
  src/CrossValidation.cpp
  src/Evaluation.cpp
  src/LeftOutClasses.cpp
  src/MetricsReport.cpp
  src/ModelBundle.cpp
  src/TorchClassifier.cpp
  src/Training.cpp)
target_include_directories(regolith_classifier PUBLIC include)
target_link_libraries(regolith_classifier
  PUBLIC regolith_classifier_data nlohmann_json::nlohmann_json
  PRIVATE ${TORCH_LIBRARIES} yaml-cpp absl::str_format ${CMAKE_DL_LIBS})
target_include_directories(regolith_classifier SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
regolith_target(regolith_classifier)
