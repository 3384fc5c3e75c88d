# Fuzz targets for every parser of outside data. Built two ways:
#  - normally (any compiler): each target links ReplayMain.cpp and CTest replays its seed corpus
#    and regression inputs (fuzz/corpus/<target>), so a crash once found stays fixed;
#  - with -DREGOLITH_FUZZ=ON under clang: real libFuzzer binaries with ASan + UBSan
#    (scripts/fuzz.sh builds and runs them).

function(regolith_fuzz_target name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE regolith_server regolith_classifier regolith_mapping
                                        regolith_tuning absl::strings GDAL::GDAL)
  if(REGOLITH_FUZZ)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    target_sources(${name} PRIVATE ReplayMain.cpp)
    add_test(NAME ${name}_corpus
             COMMAND ${name} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  endif()
  regolith_target(${name})
endfunction()

regolith_fuzz_target(telemetry FuzzTelemetry.cpp)
regolith_fuzz_target(parsers FuzzParsers.cpp)
regolith_fuzz_target(map_import FuzzMapImport.cpp)
regolith_fuzz_target(aligner FuzzAligner.cpp)
regolith_fuzz_target(requests FuzzRequests.cpp)
