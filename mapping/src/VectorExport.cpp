#include "regolith/mapping/VectorExport.h"

#include <gdal_priv.h>
#include <ogr_spatialref.h>
#include <ogrsf_frmts.h>

#include <filesystem>
#include <set>

#include "GdalSupport.h"
#include "absl/strings/str_cat.h"

namespace regolith::mapping {

absl::Status writeGeoPackageLines(const std::string& path, const std::string& layer_name,
                                  const std::string& crs, const std::vector<GeoLine>& lines) {
  gdal::registerDrivers();
  OGRSpatialReference srs;
  if (srs.SetFromUserInput(crs.c_str()) != OGRERR_NONE) {
    return absl::InvalidArgumentError(absl::StrCat("CRS '", crs, "' is not one GDAL knows"));
  }
  srs.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);  // x = longitude, y = latitude
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].points.size() < 2) {
      return absl::InvalidArgumentError(absl::StrCat("line ", i, ": fewer than two points"));
    }
  }
  GDALDriver* gpkg = GetGDALDriverManager()->GetDriverByName("GPKG");
  if (!gpkg) return absl::InternalError("GDAL has no GPKG driver");
  std::error_code ec;
  std::filesystem::remove(path, ec);  // a GeoPackage is a database: start a fresh one
  gdal::DatasetPtr ds(gpkg->Create(path.c_str(), 0, 0, 0, GDT_Unknown, nullptr));
  if (!ds) return absl::PermissionDeniedError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  OGRLayer* layer = ds->CreateLayer(layer_name.c_str(), &srs, wkbLineString, nullptr);
  if (!layer) return absl::InternalError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  std::set<std::string> reals, texts;
  for (const auto& l : lines) {
    for (const auto& [k, v] : l.numbers) reals.insert(k);
    for (const auto& [k, v] : l.strings) texts.insert(k);
  }
  for (const auto& [names, type] : {std::pair{&reals, OFTReal}, std::pair{&texts, OFTString}}) {
    for (const auto& name : *names) {
      OGRFieldDefn field(name.c_str(), type);
      if (layer->CreateField(&field) != OGRERR_NONE)
        return absl::InternalError(
            absl::StrCat(path, ": field ", name, ": ", CPLGetLastErrorMsg()));
    }
  }
  for (const auto& l : lines) {
    OGRFeature* f = OGRFeature::CreateFeature(layer->GetLayerDefn());
    OGRLineString line;
    for (const auto& p : l.points) line.addPoint(p.longitude_deg, p.latitude_deg);
    f->SetGeometry(&line);
    for (const auto& [k, v] : l.numbers) f->SetField(k.c_str(), v);
    for (const auto& [k, v] : l.strings) f->SetField(k.c_str(), v.c_str());
    const OGRErr err = layer->CreateFeature(f);
    OGRFeature::DestroyFeature(f);
    if (err != OGRERR_NONE)
      return absl::DataLossError(absl::StrCat(path, ": write failed: ", CPLGetLastErrorMsg()));
  }
  ds.reset();
  return absl::OkStatus();
}

}  // namespace regolith::mapping
