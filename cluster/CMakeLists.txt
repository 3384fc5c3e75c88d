# Studies over MPI (mpirun / srun): rank 0 schedules, the other ranks evaluate. Open MPI's C
# API is seen only by src/MpiJob.cpp; without MPI (REGOLITH_MPI=OFF or no libopenmpi-dev) the
# module builds with src/NoMpi.cpp and everything runs as one process.
option(REGOLITH_MPI "Build MPI studies (mpirun regolith tune / train --cross-validate)" ON)
if(REGOLITH_MPI)
  set(MPI_CXX_SKIP_MPICXX ON)  # the C API only, without the deprecated C++ bindings
  find_package(MPI COMPONENTS CXX)
endif()

add_library(regolith_cluster STATIC src/Message.cpp src/WorkPool.cpp src/Worker.cpp)
if(REGOLITH_MPI AND MPI_CXX_FOUND)
  target_sources(regolith_cluster PRIVATE src/MpiJob.cpp)
  target_link_libraries(regolith_cluster PRIVATE MPI::MPI_CXX)
  message(STATUS "Regolith: MPI studies on (MPI ${MPI_CXX_VERSION}, ${MPIEXEC_EXECUTABLE})")
  set(REGOLITH_HAVE_MPI ON PARENT_SCOPE)  # tests/: the mpirun test
else()
  target_sources(regolith_cluster PRIVATE src/NoMpi.cpp)
  message(STATUS "Regolith: MPI studies off (no MPI found, or REGOLITH_MPI=OFF)")
endif()
target_include_directories(regolith_cluster PUBLIC include)
target_link_libraries(regolith_cluster
  PUBLIC absl::status absl::statusor nlohmann_json::nlohmann_json
  PRIVATE absl::strings absl::str_format absl::time Threads::Threads)
regolith_target(regolith_cluster)
