// Every text parser of outside data, chosen by the input's first byte; the rest is written to a
// file and parsed as: 0 dataset spec, 1 labelled-csv log, 2 class catalogue, 3 token file,
// 4 server config (YAML), 5 search space, 6 model bundle description. Errors are expected;
// crashes are not.

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "../tests/ScratchDir.h"
#include "regolith/classifier/DatasetSpec.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/mapping/ClassCatalogue.h"
#include "regolith/server/Auth.h"
#include "regolith/server/YamlConfig.h"
#include "regolith/telemetry/LabelledCsv.h"
#include "regolith/tuning/SearchSpace.h"

namespace {

// Every input is written here; the folder goes when the fuzzer (or the corpus replay) exits.
const std::filesystem::path& workDir() {
  static const regolith::testing::ScratchDir dir("regolith-fuzz-parsers");
  static const bool bundle_made = std::filesystem::create_directories(dir / "bundle");
  (void)bundle_made;
  return dir.path();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace regolith;
  if (size < 1) return 0;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  const auto file = [&](const std::string& name) {
    const auto p = workDir() / name;
    std::ofstream(p, std::ios::binary) << text;
    return p.string();
  };
  switch (data[0] % 7) {
    case 0:
      (void)classifier::DatasetSpec::load(file("dataset.yaml"));
      break;
    case 1:
      (void)telemetry::readLabelledCsv(file("log.csv"), {"rock", "sand"});
      break;
    case 2:
      (void)mapping::ClassCatalogue::fromYaml(file("catalogue.yaml"));
      break;
    case 3:
      (void)server::Authenticator::fromYaml(file("tokens.yaml"), 4);
      break;
    case 4: {
      server::YamlConfig config;
      std::istringstream in(text);
      try {
        (void)config.from_config(in);
      } catch (const CLI::Error&) {
        // a refused file: what the server reports and exits on
      }
      break;
    }
    case 5: {
      static const auto base = *tuning::SearchSpace::paperSpace("cnn");
      static const auto known = [] {
        std::vector<std::string> names = {"learning_rate", "dropout", "batch_size"};
        for (const auto& p : base.parameters()) names.push_back(p.name);
        return names;
      }();
      (void)tuning::SearchSpace::fromYaml(file("space.yaml"), base, known);
      break;
    }
    case 6: {
      std::ofstream(workDir() / "bundle" / "bundle.yaml", std::ios::binary) << text;
      std::ofstream(workDir() / "bundle" / "weights.pt") << "";
      (void)classifier::ModelBundle::readInfo((workDir() / "bundle").string());
      break;
    }
  }
  return 0;
}
