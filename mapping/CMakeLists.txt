# FreeType (libfreetype-dev) draws the PNG legends' labels in DejaVu Sans (fonts-dejavu-core).
find_package(Freetype REQUIRED)
add_library(regolith_mapping STATIC
  src/CellStore.cpp
  src/ClassCatalogue.cpp
  src/Export.cpp
  src/GeoTiffImport.cpp
  src/OctomapExport.cpp
  src/PreviewPng.cpp
  src/TerrainOctree.cpp
  src/TextRaster.cpp
  src/TiffCompression.cpp
  src/VectorExport.cpp
  src/GeoFrame.cpp
  src/DurableMap.cpp
  src/MapStore.cpp
  src/SnapshotLibrary.cpp
  src/Grid.cpp
  src/Layers.cpp
  src/TerrainMap.cpp)
target_include_directories(regolith_mapping PUBLIC include)
target_link_libraries(regolith_mapping
  PUBLIC Eigen3::Eigen absl::status absl::statusor absl::strings
  PRIVATE nlohmann_json::nlohmann_json GDAL::GDAL PROJ::proj SQLite::SQLite3 regolith_octomap yaml-cpp absl::str_format
    Threads::Threads Freetype::Freetype)
regolith_target(regolith_mapping)
