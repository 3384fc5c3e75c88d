// End to end: the CLI's scripting contract, run as a script would run it (the real `regolith`
// binary against a real server): exit codes, --version, JSON and JSON Lines on stdout alone,
// 64-bit counters as numbers, stable output, strict config, the load test's guard, paged map
// reads and shell completion.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include "E2eSupport.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "nlohmann/json.hpp"
#include "regolith/classifier/DatasetSpec.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/Novelty.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/ServerProcess.h"

namespace regolith {
namespace {
namespace fs = std::filesystem;

struct CommandResult {
  int exit_code = -1;
  std::string out, err;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

class Scripting : public e2e::ServerSuite<Scripting> {
 public:
  // A generous grace: under the full parallel suite one stop took over 10 s (session 8), and
  // this suite is about the CLI, not shutdown latency (Fleet.Sigterm* tests that).
  static constexpr double kStopSeconds = 30;

 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(e2e::freshDir("scripting"));
    const auto trained = e2e::trainSmallModel(*dir_, (*dir_ / "models" / "cnn").string());
    ASSERT_TRUE(trained.ok()) << trained;
    // 600 m at 0.5 m: 1200 x 1200 cells, more than one gRPC message of map values.
    startServer({"--model-dir", (*dir_ / "models").string(), "--model", "cnn", "--map-origin",
                 "-300,-300", "--map-size", "600,600", "--data-dir", (*dir_ / "data").string()});
    ASSERT_NE(server_, nullptr);
    clients::RegolithClient c(server_->address());
    auto chunks = *api::chunksFromRecording(e2e::missionLog(), "scripted-rover", 4, 50);
    ASSERT_TRUE(c.stream(chunks).ok());
  }

  // Runs a shell command line; stdout and stderr apart.
  static CommandResult run(const std::string& command) {
    const fs::path out = *dir_ / "cmd.out", err = *dir_ / "cmd.err";
    const std::string line =
        command + " > " + out.string() + " 2> " + err.string() + " < /dev/null";
    const int status = std::system(line.c_str());
    CommandResult r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
  }
  static std::string cli() { return REGOLITH_CLI_BINARY; }
  static std::string at() { return " --server " + server_->address(); }
};

TEST_F(Scripting, VersionAndUsageErrors) {
  auto v = run(cli() + " --version");
  EXPECT_EQ(v.exit_code, 0);
  EXPECT_TRUE(std::regex_search(v.out, std::regex("^regolith [0-9]+\\.[0-9]+\\.[0-9]+\n$")))
      << v.out;
  v = run(std::string(REGOLITH_SERVER_BINARY) + " --version");
  EXPECT_EQ(v.exit_code, 0);
  EXPECT_TRUE(std::regex_search(v.out, std::regex("^regolith-server [0-9]+\\.[0-9]+\\.[0-9]+\n$")))
      << v.out;
  // Every usage error is exit code 2, whatever CLI11 calls it.
  for (const std::string args : {"", " map get --no-such-flag", " frobnicate", " plan --from 1",
                                 " map get --tile-size notanumber extra"}) {
    SCOPED_TRACE(args);
    EXPECT_EQ(run(cli() + args).exit_code, 2);
  }
  EXPECT_EQ(run(std::string(REGOLITH_SERVER_BINARY) + " --no-such-flag").exit_code, 2);
  EXPECT_EQ(run(cli() + " --help").exit_code, 0);
  // A flag's own rule is named before any data is read.
  for (const std::string window : {"4", "99999999999"}) {
    const auto r =
        run(cli() + " train --data no-such.yaml --out /nonexistent --best-epoch-window " + window);
    EXPECT_EQ(r.exit_code, 2) << window;
    EXPECT_NE(r.err.find("--best-epoch-window"), std::string::npos) << r.err;
  }
}

TEST_F(Scripting, JsonOnStdoutAloneWithNumbersAsNumbersInAStableOrder) {
  auto a = run(cli() + " info --json -" + at());
  ASSERT_EQ(a.exit_code, 0) << a.err;
  const auto j = nlohmann::json::parse(a.out);  // throws (fails) on any stray line
  ASSERT_TRUE(j["map"]["version"].is_number_unsigned()) << j["map"]["version"];
  EXPECT_GT(j["map"]["observed_cells"].get<std::uint64_t>(), 0u);
  EXPECT_TRUE(j["map"]["durable"].get<bool>());
  auto b = run(cli() + " info" + at());
  auto c = run(cli() + " info" + at());
  ASSERT_EQ(b.exit_code, 0);
  EXPECT_EQ(b.out, c.out) << "info printed differently on two calls";
  EXPECT_NE(b.out.find("novelty flag set to 5 % of validation windows"), std::string::npos)
      << b.out;
  auto m = run(cli() + " metrics --json -" + at());
  ASSERT_EQ(m.exit_code, 0) << m.err;
  const auto metrics = nlohmann::json::parse(m.out);
  EXPECT_TRUE(metrics["windows_total"].is_number_unsigned());
  EXPECT_GT(metrics["windows_total"].get<std::uint64_t>(), 0u);
  auto models = run(cli() + " models list" + at());
  ASSERT_EQ(models.exit_code, 0) << models.err;
  EXPECT_TRUE(std::regex_search(models.out, std::regex("cnn .* [01]\\.[0-9]{3}\n"))) << models.out;
}

TEST_F(Scripting, MapWatchWritesJsonLines) {
  auto w = run(cli() + " map watch --json - --seconds 1.5 --interval-ms 100" + at());
  ASSERT_EQ(w.exit_code, 0) << w.err;
  std::istringstream lines(w.out);
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    ++n;
    const auto j = nlohmann::json::parse(line);  // each line one whole object
    EXPECT_TRUE(j.is_object());
    EXPECT_TRUE(j["map_version"].is_number_unsigned());
  }
  EXPECT_GE(n, 1);
}

TEST_F(Scripting, MapGetPagesALargeMap) {
  auto g = run(cli() + " map get --json -" + at());
  ASSERT_EQ(g.exit_code, 0) << g.err;
  EXPECT_NE(g.err.find("1200 x 1200 cells"), std::string::npos) << g.err;
  // The pages stitch into the same values one small request gets, in north-up order.
  clients::RegolithClient c(server_->address());
  v1::GetMapRequest whole;
  whole.add_layers(v1::MAP_LAYER_OBSERVATION_COUNT);
  whole.add_layers(v1::MAP_LAYER_COST);
  whole.add_layers(v1::MAP_LAYER_CLASS_PROBABILITY);  // K layers more
  auto paged = c.getMap(whole);
  ASSERT_TRUE(paged.ok()) << paged.status();
  ASSERT_EQ(paged->geometry().rows(), 1200u);
  ASSERT_EQ(paged->geometry().columns(), 1200u);
  auto info = c.info();
  ASSERT_TRUE(info.ok());
  std::uint64_t observed = 0;
  for (float v : paged->layers(0).values()) observed += v > 0;
  EXPECT_EQ(observed, info->map().observed_cells());
  v1::GetMapRequest small = whole;  // 40 x 40 m around the mission: one page
  small.mutable_region()->set_min_x_m(-20);
  small.mutable_region()->set_min_y_m(-20);
  small.mutable_region()->set_max_x_m(20);
  small.mutable_region()->set_max_y_m(20);
  auto part = c.getMap(small);
  ASSERT_TRUE(part.ok()) << part.status();
  const int columns = static_cast<int>(part->geometry().columns());
  const int rows = static_cast<int>(part->geometry().rows());
  // Offsets of the small region inside the whole map, north-up.
  const int c0 = static_cast<int>((part->geometry().min_x_m() + 300) / 0.5 + 0.5);
  const int top = 1200 - static_cast<int>((part->geometry().min_y_m() + 300) / 0.5 + 0.5) - rows;
  ASSERT_EQ(part->layers_size(), paged->layers_size());
  int compared = 0;
  for (int l = 0; l < part->layers_size(); ++l) {
    for (int r = 0; r < rows; ++r) {
      for (int col = 0; col < columns; ++col) {
        const float a = part->layers(l).values(r * columns + col);
        const float b = paged->layers(l).values((top + r) * 1200 + c0 + col);
        if (std::isnan(a) && std::isnan(b)) continue;
        ASSERT_EQ(a, b) << "layer " << l << " row " << r << " column " << col;
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 1000);
}

TEST_F(Scripting, ConfigMistakesAreErrorsNamingFileAndKey) {
  const auto typo = *dir_ / "typo.yaml";
  std::ofstream(typo) << "sever: " << server_->address() << "\n";
  auto r = run(cli() + " info --config " + typo.string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("sever"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(typo.string()), std::string::npos) << r.err;
  r = run(cli() + " info --config " + (*dir_ / "missing.yaml").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("missing.yaml"), std::string::npos) << r.err;
  const auto broken = *dir_ / "broken.yaml";
  std::ofstream(broken) << "server: [unclosed\n";
  EXPECT_EQ(run(cli() + " info --config " + broken.string()).exit_code, 2);
  // A good one is used: the address comes from the file.
  const auto good = *dir_ / "good.yaml";
  std::ofstream(good) << "server: " << server_->address() << "\n";
  EXPECT_EQ(run(cli() + " info --config " + good.string()).exit_code, 0);
  // The server's config: a typo names the key.
  const auto server_typo = *dir_ / "server-typo.yaml";
  std::ofstream(server_typo) << "model: x\nresolutoin: 0.25\n";
  r = run(std::string(REGOLITH_SERVER_BINARY) + " --config " + server_typo.string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE((r.out + r.err).find("resolutoin"), std::string::npos) << r.out << r.err;
}

TEST_F(Scripting, LoadTestHonoursTheAddressAndKeepsOutOfDurableMaps) {
  // The server keeps its map on disk: the load test refuses before sending anything, whether
  // the address comes from --server or from $REGOLITH_SERVER.
  auto r = run(cli() + " loadtest --rovers 1 --seconds 2 --out " + (*dir_ / "lt").string() + at());
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kFailedPrecondition)) << r.err;
  EXPECT_NE(r.err.find("--into-durable-map"), std::string::npos) << r.err;
  r = run("REGOLITH_SERVER=" + server_->address() + " " + cli() +
          " loadtest --rovers 1 --seconds 2 --out " + (*dir_ / "lt").string());
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kFailedPrecondition)) << r.err;
}

TEST_F(Scripting, WindowsCanBeGivenInSeconds) {
  const std::string logs = (*dir_ / "train" / "logs").string();
  auto r = run(cli() + " data summary --data " + logs + " --window-s 2 --step-s 0.5 --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("windows of 200 samples, step 50"), std::string::npos) << r.err;  // 100 Hz
  r = run(cli() + " data summary --data " + logs + " --window-s 2 --window 300");
  EXPECT_EQ(r.exit_code, 2) << "--window-s and --window exclude each other";
  // The defaults are in seconds (2 s every 0.2 s); a window or step in samples replaces its own.
  r = run(cli() + " data summary --data " + logs);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE((r.out + r.err).find("windows of 200 samples, step 20"), std::string::npos)
      << r.out << r.err;
  r = run(cli() + " data summary --data " + logs + " --window 300");
  EXPECT_NE((r.out + r.err).find("windows of 300 samples, step 20"), std::string::npos)
      << r.out << r.err;
  r = run(cli() + " data summary --data " + logs + " --step 7");
  EXPECT_NE((r.out + r.err).find("windows of 200 samples, step 7"), std::string::npos)
      << r.out << r.err;
  r = run(cli() + " data summary --data " + logs + " --window-s 0.005");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kInvalidArgument)) << r.err;
}

// --class-weight-power P weighs each class by its inverse frequency to the power P: 0 trains
// exactly as the unweighted loss does (same seed, one deterministic pass), 1 (the default) does
// not on these unbalanced logs, and the bundle records the power.
TEST_F(Scripting, ClassWeightPowerZeroIsTheUnweightedLoss) {
  const std::string logs = (*dir_ / "train" / "logs").string();
  const auto train = [&](const std::string& name, const std::string& flags) {
    return run(cli() + " train --data " + logs + " --out " + (*dir_ / name).string() +
               " --uq none --filters 8,8 --epochs 2 --step-s 1 --block-seconds 10 --json - " +
               flags);
  };
  auto zero = train("power-0", "--class-weight-power 0");
  ASSERT_EQ(zero.exit_code, 0) << zero.err;
  auto unweighted = train("unweighted", "--no-class-weights");
  ASSERT_EQ(unweighted.exit_code, 0) << unweighted.err;
  auto inverse = train("power-1", "");
  ASSERT_EQ(inverse.exit_code, 0) << inverse.err;
  const auto a = nlohmann::json::parse(zero.out), b = nlohmann::json::parse(unweighted.out),
             c = nlohmann::json::parse(inverse.out);
  EXPECT_EQ(a["confusion"], b["confusion"]);
  EXPECT_DOUBLE_EQ(a["nll"].get<double>(), b["nll"].get<double>());
  EXPECT_NE(a["nll"].get<double>(), c["nll"].get<double>()) << "the weights change training";
  auto info = classifier::ModelBundle::readInfo((*dir_ / "power-0").string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_DOUBLE_EQ(info->provenance.training.class_weight_power, 0.0);

  auto bad = train("power-2", "--class-weight-power 2");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.err.find("--class-weight-power"), std::string::npos) << bad.err;
}

// `regolith train` trains the network again on training + validation by default (README,
// "Choosing the defaults"): it says so, the bundle records it, and eval of the validation part
// warns that those windows are no longer held out. --no-retrain-on-validation keeps the run's
// network and its held-out validation part.
TEST_F(Scripting, TrainRetrainsOnTrainingAndValidationByDefault) {
  const std::string logs = (*dir_ / "train" / "logs").string();
  const auto train = [&](const std::string& name, const std::string& flags) {
    return run(cli() + " train --data " + logs + " --out " + (*dir_ / name).string() +
               " --uq none --filters 8,8 --epochs 2 --step-s 1 --block-seconds 10 " + flags);
  };
  auto retrained = train("retrained", "");
  ASSERT_EQ(retrained.exit_code, 0) << retrained.err;
  EXPECT_NE(retrained.out.find("retrained on training + validation"), std::string::npos)
      << retrained.out;
  auto kept = train("kept", "--no-retrain-on-validation");
  ASSERT_EQ(kept.exit_code, 0) << kept.err;
  EXPECT_EQ(kept.out.find("retrained on training + validation"), std::string::npos) << kept.out;

  auto a = classifier::ModelBundle::readInfo((*dir_ / "retrained").string());
  auto b = classifier::ModelBundle::readInfo((*dir_ / "kept").string());
  ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
  EXPECT_TRUE(a->provenance.retrained_on_validation);
  EXPECT_FALSE(b->provenance.retrained_on_validation);
  ASSERT_GT(b->provenance.validation_windows, 0);
  EXPECT_EQ(a->provenance.train_windows,
            b->provenance.train_windows + b->provenance.validation_windows);
  EXPECT_EQ(a->provenance.validation_windows, 0);

  for (const auto& [name, trained_on] : {std::pair{"retrained", true}, {"kept", false}}) {
    auto r = run(cli() + " eval --model " + (*dir_ / name).string() + " --data " + logs +
                 " --part validation --json -");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["part_trained_on"].get<bool>(), trained_on) << name;
    EXPECT_EQ(j["windows"].get<int>(), b->provenance.validation_windows) << "the split's own part";
    EXPECT_EQ(r.err.find("these windows are not held out") != std::string::npos, trained_on)
        << name << ": " << r.err;
  }
  // Without the novelty statistic's quantiles (as bundles before session 27 were), another
  // operating point would be recomputed on the validation part: not on one the network trained
  // on.
  const fs::path stripped = *dir_ / "retrained-without-quantiles";
  fs::copy(*dir_ / "retrained", stripped, fs::copy_options::recursive);
  std::string yaml = slurp(stripped / "bundle.yaml");
  const auto at = yaml.find("  statistic_quantiles:");
  ASSERT_NE(at, std::string::npos);
  yaml.erase(at, yaml.find('\n', at) + 1 - at);
  std::ofstream(stripped / "bundle.yaml") << yaml;
  auto r = run(cli() + " eval --model " + stripped.string() + " --data " + logs +
               " --novelty-false-alarm 0.25");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kFailedPrecondition)) << r.err;
  EXPECT_NE(r.err.find("retrained on the validation part"), std::string::npos) << r.err;
}

// --novelty-false-alarm sets the share of validation windows the novelty threshold flags: the
// bundle records it, training says it, and on the same network (one deterministic pass) a smaller
// share flags no more of the test part's known windows than a larger one. (The run's own
// networks, not retrained: the bundles from before the quantiles were kept, which the last part
// imitates, predate retraining on validation.)
TEST_F(Scripting, NoveltyFalseAlarmSetsTheThresholdsOperatingPoint) {
  const std::string logs = (*dir_ / "train" / "logs").string();
  const auto train = [&](const std::string& name, const std::string& share) {
    return run(cli() + " train --data " + logs + " --out " + (*dir_ / name).string() +
               " --uq none --filters 8,8 --epochs 2 --step-s 1 --block-seconds 10 --json - " +
               "--no-retrain-on-validation --novelty-false-alarm " + share);
  };
  auto strict = train("novelty-0.01", "0.01");
  ASSERT_EQ(strict.exit_code, 0) << strict.err;
  auto loose = train("novelty-0.25", "0.25");
  ASSERT_EQ(loose.exit_code, 0) << loose.err;
  EXPECT_NE(loose.err.find("; 25 % of validation flagged"), std::string::npos) << loose.err;
  const auto a = nlohmann::json::parse(strict.out), b = nlohmann::json::parse(loose.out);
  EXPECT_EQ(a["confusion"], b["confusion"]) << "the share moves the threshold alone";
  EXPECT_LE(a["known_flagged_share"].get<double>(), b["known_flagged_share"].get<double>());
  EXPECT_GT(b["known_flagged_share"].get<double>(), 0.0);
  for (const auto& [name, share] : {std::pair{"novelty-0.01", 0.01}, {"novelty-0.25", 0.25}}) {
    auto bundle = classifier::ModelBundle::load((*dir_ / name).string());
    ASSERT_TRUE(bundle.ok()) << bundle.status();
    ASSERT_TRUE(bundle->info().novelty.has_value());
    EXPECT_DOUBLE_EQ(bundle->info().novelty->false_alarm, share);
  }
  auto bad = train("novelty-bad", "0.7");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.err.find("--novelty-false-alarm"), std::string::npos) << bad.err;

  // eval moves the strict bundle to the loose share from the validation quantiles it keeps: it
  // then flags about what the bundle trained at that share does (within a percentile step of the
  // threshold), and says so.
  const auto eval = [&](const std::string& name, const std::string& flags) {
    return run(cli() + " eval --model " + (*dir_ / name).string() + " --data " + logs +
               " --json - " + flags);
  };
  auto moved = eval("novelty-0.01", "--novelty-false-alarm 0.25");
  ASSERT_EQ(moved.exit_code, 0) << moved.err;
  EXPECT_NE(moved.err.find("novelty threshold: flags 25 % of validation windows "
                           "(--novelty-false-alarm)"),
            std::string::npos)
      << moved.err;
  const auto m = nlohmann::json::parse(moved.out);  // stdout: the JSON alone
  auto trained = eval("novelty-0.25", "");
  ASSERT_EQ(trained.exit_code, 0) << trained.err;
  const auto t = nlohmann::json::parse(trained.out);
  EXPECT_DOUBLE_EQ(m["novelty_false_alarm"].get<double>(), 0.25);
  EXPECT_NEAR(m["known_flagged_share"].get<double>(), t["known_flagged_share"].get<double>(), 0.05);
  EXPECT_GT(m["known_flagged_share"].get<double>(), a["known_flagged_share"].get<double>());

  // A bundle from before the quantiles were kept: eval recomputes them from the validation part,
  // says so, and lands near the same operating point.
  const fs::path older = *dir_ / "novelty-0.01-older";
  fs::create_directories(older);
  for (const auto& f : fs::directory_iterator(*dir_ / "novelty-0.01"))
    fs::copy(f.path(), older / f.path().filename());
  std::string yaml = slurp(older / "bundle.yaml");
  const auto at = yaml.find("  statistic_quantiles:");
  ASSERT_NE(at, std::string::npos);
  yaml.erase(at, yaml.find('\n', at) + 1 - at);
  std::ofstream(older / "bundle.yaml") << yaml;
  auto recomputed = eval("novelty-0.01-older", "--novelty-false-alarm 0.25");
  ASSERT_EQ(recomputed.exit_code, 0) << recomputed.err;
  EXPECT_NE(recomputed.err.find("recomputed from its"), std::string::npos) << recomputed.err;
  const auto r = nlohmann::json::parse(recomputed.out);
  EXPECT_GT(r["novelty_quantiles_recomputed_from"].get<int>(), 0);
  EXPECT_FALSE(m.contains("novelty_quantiles_recomputed_from")) << "that bundle kept them";
  EXPECT_NEAR(r["known_flagged_share"].get<double>(), t["known_flagged_share"].get<double>(), 0.05);
  EXPECT_GT(r["known_flagged_share"].get<double>(), a["known_flagged_share"].get<double>());
}

// `models load NAME --novelty-false-alarm SHARE` gives the model an operating point of its own:
// the server reports it, the same mission scores higher against the looser threshold, and a
// plain load returns to the bundle's own share. (A looser share, because this small model's few
// validation windows put its 5 % threshold near their largest statistic already.)
TEST_F(Scripting, ModelsLoadSetsTheModelsOwnNoveltyShare) {
  clients::RegolithClient c(server_->address());
  const auto score_sum = [&](const std::string& rover) {
    auto estimates = c.stream(*api::chunksFromRecording(e2e::missionLog(), rover, 4, 50));
    EXPECT_TRUE(estimates.ok()) << estimates.status();
    double sum = 0;
    for (const auto& e : *estimates) sum += e.novelty_score();
    return sum;
  };
  const fs::path json = *dir_ / "loaded.json";
  auto loose =
      run(cli() + " models load cnn --novelty-false-alarm 0.3 --json " + json.string() + at());
  ASSERT_EQ(loose.exit_code, 0) << loose.err;
  EXPECT_NE(loose.out.find("novelty flag set to 30 % of validation windows"), std::string::npos)
      << loose.out;
  EXPECT_DOUBLE_EQ(nlohmann::json::parse(slurp(json))["novelty_false_alarm"].get<double>(), 0.3);
  auto info = run(cli() + " info" + at());
  EXPECT_NE(info.out.find("novelty flag set to 30 % of validation windows"), std::string::npos)
      << info.out;
  const double loose_sum = score_sum("loose-share-rover");

  auto own = run(cli() + " models load cnn" + at());
  ASSERT_EQ(own.exit_code, 0) << own.err;
  EXPECT_NE(own.out.find("novelty flag set to 5 % of validation windows"), std::string::npos)
      << own.out;
  const double own_sum = score_sum("own-share-rover");
  ASSERT_GT(own_sum, 0);
  // A lower threshold multiplies every score (here, streaming twice moves the sum by 0.05 %).
  EXPECT_GT(loose_sum, 1.01 * own_sum) << "the request's share did not move the threshold";

  EXPECT_EQ(run(cli() + " models load cnn --novelty-false-alarm 0.7" + at()).exit_code, 2);
  v1::LoadModelRequest request;
  request.set_name("cnn");
  request.set_novelty_false_alarm(0.7);
  auto refused = c.loadModel(request);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(refused.status().message()).find("novelty_false_alarm"), std::string::npos)
      << refused.status();
  auto after = c.info();
  ASSERT_TRUE(after.ok()) << after.status();
  EXPECT_DOUBLE_EQ(after->model().novelty_false_alarm(), 0.05) << "a refused load changed it";
}

// The spectrogram's frame and hop, like the windows, are given in seconds and kept in the bundle
// in the network's samples (100 Hz logs).
TEST_F(Scripting, SpectrogramFramesAreGivenInSeconds) {
  const std::string logs = (*dir_ / "train" / "logs").string();
  const fs::path out = *dir_ / "spectrogram";
  auto r = run(cli() + " train --data " + logs + " --out " + out.string() +
               " --front-end spectrogram --spectrogram-frame-s 0.32 --spectrogram-hop-s 0.08 "
               "--filters 8,8 --kernels 3,3 --pool 1 --epochs 1 --step-s 1 --block-seconds 10");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto bundle = classifier::ModelBundle::load(out.string());
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  EXPECT_EQ(bundle->info().spec.front_end, "spectrogram");
  EXPECT_EQ(bundle->info().spec.spectrogram_frame, 32);
  EXPECT_EQ(bundle->info().spec.spectrogram_hop, 8);

  // An ensemble's raw+spectrogram member needs the frames too, though the base front end is raw.
  const fs::path mixed = *dir_ / "mixed";
  r = run(cli() + " train --data " + logs + " --out " + mixed.string() +
          " --uq ensemble --members 2 --member-front-ends raw,raw+spectrogram "
          "--spectrogram-frame-s 0.32 --spectrogram-hop-s 0.08 --spectrogram-filters 6 "
          "--spectrogram-kernels 3 --filters 8,8 --kernels 3,3 --epochs 1 --step-s 1 "
          "--block-seconds 10");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto mixed_bundle = classifier::ModelBundle::load(mixed.string());
  ASSERT_TRUE(mixed_bundle.ok()) << mixed_bundle.status();
  EXPECT_EQ(mixed_bundle->info().spec.member_front_ends,
            (std::vector<std::string>{"raw", "raw+spectrogram"}));
  EXPECT_EQ(mixed_bundle->info().spec.spectrogram_frame, 32);
  r = run(cli() + " train --data " + logs + " --out " + mixed.string() +
          " --uq ensemble --members 3 --member-front-ends raw,raw+spectrogram --epochs 1");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kInvalidArgument)) << r.err;
  EXPECT_NE(r.err.find("member_front_ends: one per ensemble member (3), got 2"), std::string::npos)
      << r.err;
  r = run(cli() + " train --data " + logs + " --out " + mixed.string() +
          " --uq mc-dropout --member-front-ends raw,raw --epochs 1");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kInvalidArgument)) << r.err;
  EXPECT_NE(r.err.find("--member-front-ends: only an ensemble's members"), std::string::npos)
      << r.err;

  r = run(cli() + " train --data " + logs + " --out " + out.string() +
          " --front-end spectrogram --spectrogram-frame-s 3 --epochs 1");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kInvalidArgument)) << r.err;
  EXPECT_NE(r.err.find("--spectrogram-frame-s 3 at 100 Hz is 300 samples"), std::string::npos)
      << r.err;
}

// `regolith fit` on a small simulated set within a small budget: a bundle the server can load,
// never worse than the defaults on validation, its report and its study.
// The training and validation window counts fit's first progress line states ("windows train
// T / validation V"); -1 each when the line is missing.
std::pair<int, int> fitParts(const std::string& progress) {
  int train = -1, validation = -1;
  const auto at = progress.find("windows train ");
  if (at != std::string::npos)
    std::sscanf(progress.c_str() + at, "windows train %d / validation %d", &train, &validation);
  return {train, validation};
}

TEST_F(Scripting, FitSearchesWithinItsBudgetAndNeverLosesToTheDefaults) {
  const std::string logs = (*dir_ / "train" / "logs").string();
  const fs::path out = *dir_ / "fit";
  auto r = run(cli() + " fit --data " + logs + " --out " + out.string() +
               " --budget 40s --epochs 4 --step-s 0.5 --block-seconds 10 --novelty-false-alarm 0.1 "
               "--json -");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.err.find("[fit "), std::string::npos) << "progress with the time used, on stderr";
  const auto j = nlohmann::json::parse(r.out);  // stdout: the JSON alone
  EXPECT_LE(j["model"]["validation_loss"].get<double>(),
            j["defaults"]["validation_loss"].get<double>());
  EXPECT_GE(j["study"]["runs"].get<int>(), 1) << "40 s leave room for a few runs";
  EXPECT_LT(j["seconds"].get<double>(), 40 + 30);
  EXPECT_DOUBLE_EQ(j["over_budget_s"].get<double>(),
                   std::max(0.0, j["seconds"].get<double>() - 40));
  EXPECT_LE(j["smallest_search_budget_s"].get<double>(), 40) << "a search ran in 40 s";
  EXPECT_GT(j["test"]["accuracy"].get<double>(), 0.6);
  EXPECT_TRUE(fs::exists(out / "report.html"));
  EXPECT_TRUE(fs::exists(out / "fit.json"));
  EXPECT_TRUE(fs::exists(out / "study" / "runs.jsonl"));
  {  // every run of the search chose its level offsets, and says what it trained with
    std::ifstream runs(out / "study" / "runs.jsonl");
    int lines = 0;
    for (std::string line; std::getline(runs, line); ++lines) {
      const auto run = nlohmann::json::parse(line);
      EXPECT_TRUE(run["config"].contains("level_offsets")) << line;
    }
    EXPECT_GE(lines, 1);
  }
  EXPECT_TRUE(j["model"].contains("augment_offsets")) << r.out;
  auto bundle = classifier::ModelBundle::load(out.string());
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  ASSERT_TRUE(bundle->info().novelty.has_value());
  EXPECT_TRUE(bundle->info().novelty->density.has_value());
  // All four signals, the retrained network's features included, as a trained bundle has.
  EXPECT_TRUE(bundle->info().novelty->feature_density.has_value());
  EXPECT_TRUE(bundle->info().novelty->waveform.has_value());
  EXPECT_DOUBLE_EQ(bundle->info().novelty->false_alarm, 0.1);
  // Retrained up to each member's best epoch, at the run's own learning rates over those epochs,
  // on training + validation, with the run's temperature.
  const auto& retrained = j["retrained"];
  const auto& provenance = bundle->info().provenance;
  EXPECT_EQ(provenance.training.schedule_epochs, j["model"]["epochs"].get<int>());
  EXPECT_EQ(retrained["schedule_epochs"], j["model"]["epochs"]);
  const auto member_best = j["model"]["member_best_epochs"].get<std::vector<int>>();
  ASSERT_EQ(member_best.size(), 3u) << "the defaults' three members";
  EXPECT_EQ(provenance.training.member_epochs, member_best);
  EXPECT_EQ(provenance.training.epochs, *std::max_element(member_best.begin(), member_best.end()));
  EXPECT_NEAR(bundle->info().spec.temperature, j["model"]["temperature"].get<double>(), 1e-5);
  EXPECT_NEAR(retrained["temperature"].get<double>(), j["model"]["temperature"].get<double>(),
              1e-9);
  const auto [train_part, validation_part] = fitParts(r.err);
  ASSERT_GT(train_part, 0) << r.err;
  ASSERT_GT(validation_part, 0) << r.err;
  EXPECT_EQ(retrained["train_windows"].get<int>(), train_part + validation_part);
  EXPECT_EQ(retrained["calibration_windows"].get<int>(), 0);
  EXPECT_EQ(provenance.train_windows, train_part + validation_part);
  // The novelty flag's false alarms on the test part, in fit.json and on the progress stream.
  ASSERT_TRUE(j.contains("known_flagged_share")) << r.out;
  const double false_alarms = j["known_flagged_share"].get<double>();
  EXPECT_GE(false_alarms, 0.0);
  EXPECT_LE(false_alarms, 1.0);
  EXPECT_NE(r.err.find(absl::StrFormat("novelty flag: %.1f %% of known-terrain windows",
                                       100.0 * false_alarms)),
            std::string::npos)
      << r.err;
  // fit warns of a temperature at its bound as train does, and only then.
  EXPECT_EQ(r.err.find("temperature is at its lower bound") != std::string::npos,
            j["model"]["temperature_at_lower_bound"].get<bool>())
      << r.err;

  r = run(cli() + " fit --data " + logs + " --out " + out.string() + " --budget 20x");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kInvalidArgument)) << r.err;
  EXPECT_NE(r.err.find("--budget"), std::string::npos) << r.err;
}

// A fit whose fold holds a class's only recording (Vulpi's DIRT_ROAD) leaves the class out of the
// model, as train does, and scores its test windows as unseen terrain in fit.json; given a budget
// it cannot hold, it says so and still delivers.
TEST_F(Scripting, FitScoresAClassItsSplitLeavesOutAsUnseenTerrain) {
  const fs::path out = *dir_ / "fit-unseen";
  auto r = run(cli() + " fit --data " + REGOLITH_SOURCE_DIR + "/data/specs/vulpi.yaml --out " +
               out.string() +
               " --split-by recording --folds 3 --fold 0 --budget 0.5s --epochs 2 --step-s 0.5"
               " --hold-out-calibration --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const auto j = nlohmann::json::parse(r.out);
  // Half a second cannot hold loading Vulpi and training the defaults, let alone the final fit:
  // fit says so as soon as it knows, still delivers the defaults, and says by how much it ran
  // over.
  EXPECT_NE(r.err.find("warning: the budget cannot hold the defaults' final fit"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("a search needs a budget of at least"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("over the budget: test accuracy"), std::string::npos) << r.err;
  EXPECT_EQ(j["chosen"], "defaults");
  EXPECT_GT(j["over_budget_s"].get<double>(), 0.0);
  EXPECT_NEAR(j["over_budget_s"].get<double>(), j["seconds"].get<double>() - 0.5, 1e-9);
  EXPECT_GT(j["smallest_search_budget_s"].get<double>(), 0.5);
  ASSERT_TRUE(j.contains("unseen_terrain")) << "fold 0 of 3 holds DIRT_ROAD's recording";
  EXPECT_EQ(j["unseen_terrain"]["classes"], nlohmann::json::array({"DIRT_ROAD"}));
  EXPECT_GT(j["unseen_terrain"]["windows"].get<int>(), 100);  // 81 s every 0.5 s
  EXPECT_EQ(j["test"]["confusion"].size(), 3u) << "the model has the three classes it trained";
  EXPECT_NE(r.err.find("unseen terrain (DIRT_ROAD)"), std::string::npos) << r.err;
  auto bundle = classifier::ModelBundle::load(out.string());
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  EXPECT_EQ(bundle->info().provenance.split_classes.size(), 4u);
  // --hold-out-calibration: the retrained network's own temperature, fitted on the validation
  // windows it did not train on.
  const auto& retrained = j["retrained"];
  const auto& provenance = bundle->info().provenance;
  EXPECT_GT(retrained["calibration_windows"].get<int>(), 0);
  EXPECT_EQ(provenance.validation_windows, retrained["calibration_windows"].get<int>());
  EXPECT_EQ(provenance.train_windows, retrained["train_windows"].get<int>());
  EXPECT_NEAR(bundle->info().spec.temperature, retrained["temperature"].get<double>(), 1e-5);
  EXPECT_NE(r.err.find("the other half"), std::string::npos) << r.err;
  const auto [train_part, validation_part] = fitParts(r.err);
  EXPECT_EQ(retrained["train_windows"].get<int>() + retrained["calibration_windows"].get<int>(),
            train_part + validation_part)
      << "every training and validation window on one side";
}

// `eval --inference-precision` runs a bundle in another arithmetic than its own, so a user can
// check int16 against fp32 on their own logs; the JSON says what ran.
TEST_F(Scripting, EvalRunsTheBundleInTheArithmeticAskedFor) {
  const std::string eval = cli() + " eval --model " + (*dir_ / "models" / "cnn").string() +
                           " --data " + (*dir_ / "train" / "logs").string() + " --json -";
  auto own = run(eval);
  ASSERT_EQ(own.exit_code, 0) << own.err;
  const auto fp32 = nlohmann::json::parse(own.out);
  EXPECT_EQ(fp32["inference_precision"], "fp32") << "the bundle's own";
  auto bad = run(eval + " --inference-precision int8");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.err.find("--inference-precision"), std::string::npos) << bad.err;
  auto asked = run(eval + " --inference-precision int16");
  ASSERT_EQ(asked.exit_code, 0) << asked.err;
  const auto int16 = nlohmann::json::parse(asked.out);
  if (int16["inference_precision"] != "int16") GTEST_SKIP() << "no 16-bit multiply-add here";
  EXPECT_EQ(int16["windows"], fp32["windows"]);
  EXPECT_NEAR(int16["accuracy"].get<double>(), fp32["accuracy"].get<double>(), 0.01);
  EXPECT_NEAR(int16["ece_top_label"].get<double>(), fp32["ece_top_label"].get<double>(), 0.005);
  // null when the test part holds no error to rank (this tiny site's model may make none).
  ASSERT_EQ(int16["auroc_error_entropy"].is_null(), fp32["auroc_error_entropy"].is_null());
  if (!fp32["auroc_error_entropy"].is_null()) {
    EXPECT_NEAR(int16["auroc_error_entropy"].get<double>(),
                fp32["auroc_error_entropy"].get<double>(), 0.005);
  }
}

TEST_F(Scripting, EvalWritesOneRowPerTestWindow) {
  const std::string model = (*dir_ / "models" / "cnn").string();
  const std::string logs = (*dir_ / "train" / "logs").string();
  const auto csv = *dir_ / "predictions.csv", jsonl = *dir_ / "predictions.jsonl";
  auto r = run(cli() + " eval --model " + model + " --data " + logs + " --json - --predictions " +
               csv.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto metrics = nlohmann::json::parse(r.out);
  const auto windows = metrics["windows"].get<std::size_t>();
  ASSERT_EQ(
      run(cli() + " eval --model " + model + " --data " + logs + " --predictions " + jsonl.string())
          .exit_code,
      0);
  std::istringstream rows(slurp(csv));
  std::string line;
  std::getline(rows, line);
  EXPECT_EQ(line,
            "\"recording\",\"start_ns\",\"end_ns\",\"label\",\"predicted\",\"p_rock\",\"p_sand\","
            "\"predictive_entropy_nats\",\"expected_entropy_nats\",\"mutual_information_nats\","
            "\"novelty_score\",\"novel\",\"terrain_density_nll\",\"feature_density_nll\","
            "\"waveform_residual\"");
  std::size_t csv_rows = 0;
  while (std::getline(rows, line)) ++csv_rows;
  EXPECT_EQ(csv_rows, windows);
  std::istringstream objects(slurp(jsonl));
  std::size_t correct = 0, n = 0, novel = 0;
  while (std::getline(objects, line)) {
    const auto j = nlohmann::json::parse(line);
    ++n;
    novel += j["novel"].get<bool>();
    EXPECT_NEAR(j["p_rock"].get<double>() + j["p_sand"].get<double>(), 1.0, 1e-4);
    EXPECT_GT(j["end_ns"].get<std::int64_t>(), j["start_ns"].get<std::int64_t>());
    EXPECT_GE(j["mutual_information_nats"].get<double>(), -1e-6);
    // Half a squared Mahalanobis distance: never negative.
    EXPECT_GE(j["feature_density_nll"].get<double>(), 0.0);
    EXPECT_TRUE(j["label"] == "rock" || j["label"] == "sand") << j["label"];
    correct += j["label"] == j["predicted"];
  }
  EXPECT_EQ(n, windows);
  EXPECT_LT(novel, n) << "the threshold is the validation's 95th percentile";
  // The rows are the metrics' windows: their accuracy is the reported one.
  EXPECT_NEAR(static_cast<double>(correct) / n, metrics["accuracy"].get<double>(), 1e-9);
}

// `--part` predicts the bundle's training or validation windows instead of its test part (a
// reference set for a user's own detector), and `--prediction-vectors` adds what the head sees
// and the terrain signature to each row.
TEST_F(Scripting, EvalPredictsAnyPartOfTheSplitWithItsVectors) {
  const std::string model = (*dir_ / "models" / "cnn").string();
  const std::string eval =
      cli() + " eval --model " + model + " --data " + (*dir_ / "train" / "logs").string();
  auto bundle = classifier::ModelBundle::load(model);
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  const auto& info = bundle->info();
  const auto& provenance = info.provenance;
  for (const auto& [part, windows] : {std::pair{std::string("train"), provenance.train_windows},
                                      {"validation", provenance.validation_windows},
                                      {"test", provenance.test_windows}}) {
    auto r = run(eval + " --part " + part + " --json -");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["part"], part);
    EXPECT_EQ(j["windows"].get<int>(), windows) << part;
    EXPECT_NE(r.err.find(part + " part: blocks split"), std::string::npos) << r.err;
  }

  const auto csv = *dir_ / "vectors.csv", jsonl = *dir_ / "vectors.jsonl";
  ASSERT_EQ(
      run(eval + " --part validation --prediction-vectors --predictions " + csv.string()).exit_code,
      0);
  auto r = run(eval + " --part validation --prediction-vectors --predictions " + jsonl.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::istringstream rows(slurp(csv));
  std::string header;
  std::getline(rows, header);
  const int features = bundle->classifier().featureCount();
  EXPECT_NE(header.find(absl::StrCat("\"feature_", features - 1, "\"")), std::string::npos);
  EXPECT_EQ(header.find(absl::StrCat("\"feature_", features, "\"")), std::string::npos);
  const auto& first = info.input_channels.front();
  EXPECT_NE(header.find("\"signature_" + first + "_log_spread\""), std::string::npos) << header;
  // Every row's features are the network's: the bundle's feature density scores them as the
  // row says.
  ASSERT_TRUE(info.novelty && info.novelty->feature_density);
  std::istringstream objects(slurp(jsonl));
  std::string line;
  int n = 0;
  while (std::getline(objects, line)) {
    const auto j = nlohmann::json::parse(line);
    classifier::FeatureMatrix f(1, features);
    for (int k = 0; k < features; ++k) f(0, k) = j[absl::StrCat("feature_", k)].get<float>();
    EXPECT_NEAR(info.novelty->feature_density->score(f)[0], j["feature_density_nll"].get<double>(),
                1e-3 * (1 + std::abs(j["feature_density_nll"].get<double>())));
    int signature = 0;
    for (const auto& [key, value] : j.items()) signature += key.rfind("signature_", 0) == 0;
    EXPECT_EQ(signature,
              static_cast<int>(info.input_channels.size()) * classifier::kSignaturePerChannel);
    ++n;
  }
  EXPECT_EQ(n, provenance.validation_windows);

  r = run(eval + " --part calibration");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("--part"), std::string::npos) << r.err;
  r = run(eval + " --prediction-vectors");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kInvalidArgument)) << r.err;
  EXPECT_NE(r.err.find("--prediction-vectors needs --predictions"), std::string::npos) << r.err;
}

TEST_F(Scripting, EvalDefaultsToTheSplitTheModelWasTrainedOn) {
  // The model was trained with 10-s blocks (trainSmallModel); eval with no split flag must score
  // that split's test part, not one cut from the CLI's 20-s default (training windows among it).
  const std::string model = (*dir_ / "models" / "cnn").string();
  const std::string data = (*dir_ / "train" / "logs").string();
  auto own = run(cli() + " eval --model " + model + " --data " + data + " --json -");
  ASSERT_EQ(own.exit_code, 0) << own.err;
  EXPECT_NE(own.err.find("test part: blocks split (10-s blocks), seed 1"), std::string::npos)
      << own.err;
  auto same =
      run(cli() + " eval --model " + model + " --data " + data + " --block-seconds 10 --json -");
  ASSERT_EQ(same.exit_code, 0) << same.err;
  auto other =
      run(cli() + " eval --model " + model + " --data " + data + " --block-seconds 20 --json -");
  ASSERT_EQ(other.exit_code, 0) << other.err;
  const auto a = nlohmann::json::parse(own.out), b = nlohmann::json::parse(same.out),
             c = nlohmann::json::parse(other.out);
  EXPECT_EQ(a["windows"], b["windows"]);
  EXPECT_EQ(a["confusion"], b["confusion"]);
  EXPECT_NE(a["windows"], c["windows"]) << "a flag given still overrides the bundle's split";
}

TEST_F(Scripting, SimulateRefusesAWheelClockFasterThanTheLog) {
  const auto out = *dir_ / "fast-wheels";
  auto r = run(cli() + " simulate --out " + out.string() + " --rate-hz 50 --wheel-rate-hz 80");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kInvalidArgument)) << r.err;
  EXPECT_NE(r.err.find("--wheel-rate-hz 80 exceeds --rate-hz 50"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out / "site.tif")) << "nothing is written";
}

// Five classes from the command line, as a robot with more terrains than rock and sand logs
// them: the spec beside the logs names them all, in the site's label order.
TEST_F(Scripting, SimulateWritesASiteWithFiveClasses) {
  const auto out = *dir_ / "five-classes";
  auto r = run(cli() + " simulate --out " + out.string() +
               " --traverses 1 --waypoints 3 --width 60 --height 60 --gravel 0.3 --bedrock 0.3"
               " --crust 0.3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto spec = classifier::DatasetSpec::load((out / "logs" / "dataset.yaml").string());
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->classes,
            (std::vector<std::string>{"rock", "sand", "gravel", "bedrock", "crust"}));
  r = run(cli() + " simulate --out " + (*dir_ / "no-crust").string() + " --crust 1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("--crust"), std::string::npos) << r.err;
}

TEST_F(Scripting, EvalOnUnseenClassesScoresThemAsNovelTerrain) {
  // A site with gravel, which the model never saw: its windows are unseen terrain.
  const auto gravel = *dir_ / "gravel";
  auto r = run(cli() + " simulate --out " + gravel.string() +
               " --traverses 2 --waypoints 3 --width 60 --height 60 --gravel 0.5 --seed 5");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto predictions = *dir_ / "gravel.jsonl";
  r = run(cli() + " eval --model " + (*dir_ / "models" / "cnn").string() + " --data " +
          (gravel / "logs").string() + " --json - --predictions " + predictions.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_TRUE(j.contains("unseen_terrain")) << r.out;
  const auto& u = j["unseen_terrain"];
  EXPECT_EQ(u["classes"], nlohmann::json::array({"gravel"}));
  EXPECT_GT(u["windows"].get<int>(), 0);
  for (const char* k : {"auroc_entropy", "auroc_mutual_information"}) {
    EXPECT_GE(u[k].get<double>(), 0.0);
    EXPECT_LE(u[k].get<double>(), 1.0);
  }
  // The metrics cover the known windows only; the rows cover all, gravel kept by name.
  std::istringstream rows(slurp(predictions));
  std::string line;
  int gravel_rows = 0, all_rows = 0, known_flagged = 0;
  while (std::getline(rows, line)) {
    const auto row = nlohmann::json::parse(line);
    ++all_rows;
    gravel_rows += row["label"] == "gravel";
    known_flagged += row["label"] != "gravel" && row["novel"].get<bool>();
    EXPECT_NE(row["predicted"], "gravel");
  }
  EXPECT_EQ(gravel_rows, u["windows"].get<int>());
  EXPECT_EQ(all_rows, j["windows"].get<int>() + gravel_rows);
  // The false alarms: known windows flagged novel, the rows' share.
  ASSERT_TRUE(j.contains("known_flagged_share")) << r.out;
  EXPECT_DOUBLE_EQ(j["known_flagged_share"].get<double>(),
                   static_cast<double>(known_flagged) / j["windows"].get<int>());

  // Every log of this site has windows in the split's train part, so --unseen-from-untrained-logs
  // adds none of their other parts' gravel windows: they would share a drive with training.
  r = run(cli() + " eval --model " + (*dir_ / "models" / "cnn").string() + " --data " +
          (gravel / "logs").string() + " --unseen-from-untrained-logs --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["unseen_terrain"]["windows"], u["windows"]) << r.out;

  // Known terrain is scored on the split of the model's own classes: the same windows, the same
  // numbers as an eval of the site's spec without gravel (no training window can slip in).
  std::string spec = slurp(gravel / "logs" / "dataset.yaml");
  const auto at = spec.find("classes:");
  ASSERT_NE(at, std::string::npos);
  spec.replace(at, spec.find('\n', at) - at, "classes: [rock, sand]");
  std::ofstream(gravel / "logs" / "known.yaml") << spec;
  r = run(cli() + " eval --model " + (*dir_ / "models" / "cnn").string() + " --data " +
          (gravel / "logs" / "known.yaml").string() + " --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto k = nlohmann::json::parse(r.out);
  EXPECT_FALSE(k.contains("unseen_terrain"));
  EXPECT_EQ(k["windows"], j["windows"]);
  EXPECT_EQ(k["confusion"], j["confusion"]);
  EXPECT_DOUBLE_EQ(k["accuracy"].get<double>(), j["accuracy"].get<double>());
}

// With whole recordings held out, Vulpi's one DIRT_ROAD recording is in no test part, so a model
// trained without the class has no unseen test windows; --unseen-from-untrained-logs scores all
// of that recording's windows (no training window comes from it), the known ones unchanged.
TEST_F(Scripting, EvalScoresAOneRecordingClassAsUnseenFromItsUntrainedLog) {
  const std::string vulpi = std::string(REGOLITH_SOURCE_DIR) + "/data/specs/vulpi.yaml";
  std::string spec = slurp(vulpi);
  spec.replace(spec.find("classes:"),
               spec.find('\n', spec.find("classes:")) - spec.find("classes:"),
               "classes: [CONCRETE, PLOUGHED, UNPLOUGHED]");
  spec.replace(spec.find("root:"), spec.find('\n', spec.find("root:")) - spec.find("root:"),
               "root: " + std::string(REGOLITH_SOURCE_DIR) + "/../shared/data/vulpi");
  const auto known = *dir_ / "vulpi-known.yaml", model = *dir_ / "no-dirt-road";
  std::ofstream(known) << spec;
  auto r = run(cli() + " train --data " + known.string() + " --out " + model.string() +
               " --split-by recording --window 100 --step 50 --uq none --filters 8,8 --epochs 1"
               " --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto trained = nlohmann::json::parse(r.out);
  const std::string eval = cli() + " eval --model " + model.string() + " --data " + vulpi;
  r = run(eval + " --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto plain = nlohmann::json::parse(r.out);
  EXPECT_FALSE(plain.contains("unseen_terrain")) << r.out;
  // train reports the false alarms on its test part that eval finds (one deterministic pass).
  ASSERT_TRUE(trained.contains("known_flagged_share")) << trained.dump();
  EXPECT_DOUBLE_EQ(trained["known_flagged_share"].get<double>(),
                   plain["known_flagged_share"].get<double>());
  r = run(eval + " --unseen-from-untrained-logs --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto every = nlohmann::json::parse(r.out);
  ASSERT_TRUE(every.contains("unseen_terrain")) << r.out;
  EXPECT_EQ(every["unseen_terrain"]["classes"], nlohmann::json::array({"DIRT_ROAD"}));
  // 81 s at 50 Hz, 2-s windows every 1 s, less idle stretches: dozens of windows.
  EXPECT_GT(every["unseen_terrain"]["windows"].get<int>(), 30);
  EXPECT_EQ(every["windows"], plain["windows"]);
  EXPECT_EQ(every["confusion"], plain["confusion"]);
}

// `eval --model DIR` on a cross-validation's folder evaluates every fold's bundle on its own fold:
// the same figures as training printed (one deterministic pass), the out-of-fold figures over
// every fold's windows, and one predictions file with a fold column. With recordings held out one
// fold model lacks DIRT_ROAD, so the CSV's header merges the folds' columns.
TEST_F(Scripting, EvalOnACrossValidationFolderScoresEveryFoldOnItsOwn) {
  const auto cv_dir = *dir_ / "cv";
  const std::string vulpi = std::string(REGOLITH_SOURCE_DIR) + "/data/specs/vulpi.yaml";
  auto r = run(cli() + " train --data " + vulpi + " --out " + cv_dir.string() +
               " --split-by recording --folds 3 --cross-validate --window 100 --step 25 --uq none "
               "--filters 8,8 --epochs 2 --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto trained = nlohmann::json::parse(r.out);
  const auto csv = *dir_ / "cv.csv", jsonl = *dir_ / "cv.jsonl";
  const std::string eval = cli() + " eval --model " + cv_dir.string() + " --data " + vulpi;
  r = run(eval + " --json - --predictions " + csv.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["per_fold"].size(), 3u);
  int windows = 0, unseen = 0;
  for (std::size_t k = 0; k < 3; ++k) {
    const auto &a = j["per_fold"][k], &b = trained["per_fold"][k];
    EXPECT_EQ(a["confusion"], b["confusion"]) << "fold " << k;
    EXPECT_DOUBLE_EQ(a["accuracy"].get<double>(), b["accuracy"].get<double>());
    windows += a["windows"].get<int>();
    if (a.contains("unseen_terrain")) unseen += a["unseen_terrain"]["windows"].get<int>();
  }
  EXPECT_GT(unseen, 0) << "one fold held out DIRT_ROAD's only recording";
  EXPECT_EQ(j["out_of_fold"]["windows"], windows);
  for (const auto& [key, value] : trained["out_of_fold"].items()) {  // the same, to rounding
    EXPECT_NEAR(j["out_of_fold"][key].get<double>(), value.get<double>(), 1e-6) << key;
  }
  EXPECT_EQ(j["part"], "test");

  std::istringstream rows(slurp(csv));
  std::string line;
  std::getline(rows, line);
  EXPECT_EQ(line.rfind("\"fold\",\"recording\",", 0), 0u) << line;
  EXPECT_NE(line.find("\"p_CONCRETE\",\"p_DIRT_ROAD\",\"p_PLOUGHED\""), std::string::npos) << line;
  int csv_rows = 0;
  while (std::getline(rows, line)) ++csv_rows;
  EXPECT_EQ(csv_rows, windows + unseen) << "every test window of every fold, unseen ones too";
  ASSERT_EQ(run(eval + " --predictions " + jsonl.string()).exit_code, 0);
  std::istringstream objects(slurp(jsonl));
  std::set<int> folds_seen;
  int without_dirt = 0;
  while (std::getline(objects, line)) {
    const auto row = nlohmann::json::parse(line);
    folds_seen.insert(row["fold"].get<int>());
    without_dirt += !row.contains("p_DIRT_ROAD");
  }
  EXPECT_EQ(folds_seen, (std::set<int>{0, 1, 2}));
  EXPECT_GT(without_dirt, 0) << "the fold model without DIRT_ROAD gives it no probability";

  r = run(eval + " --fold 1");
  EXPECT_EQ(r.exit_code, 10 + static_cast<int>(absl::StatusCode::kInvalidArgument)) << r.err;
  EXPECT_NE(r.err.find("fold-K"), std::string::npos) << r.err;
}

TEST_F(Scripting, JsonLogsLeaveStdoutToJsonLines) {
  // SIGTERM after a few seconds: the server starts, logs, stops gracefully.
  auto r = run("timeout -s TERM 6 " + std::string(REGOLITH_SERVER_BINARY) + " --model " +
               (*dir_ / "models" / "cnn").string() + " --address 127.0.0.1:0 --log-format json");
  std::istringstream lines(r.out);
  std::string line;
  bool listening = false, stopped = false;
  while (std::getline(lines, line)) {
    const auto j = nlohmann::json::parse(line);  // a plain line here would throw
    listening |= j["event"] == "listening" && j["port"].get<int>() > 0;
    stopped |= j["event"] == "stopped";
  }
  EXPECT_TRUE(listening) << r.out;
  EXPECT_TRUE(stopped) << r.out;
  EXPECT_NE(r.err.find("listening on port"), std::string::npos) << r.err;
}

TEST_F(Scripting, BashCompletionCompletesCommandsAndFlags) {
  auto r = run(cli() + " completion bash");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto script = *dir_ / "completion.bash";
  std::ofstream(script) << r.out;
  const auto complete = [&](const std::string& words, int cword) {
    return run("bash -c 'source " + script.string() + "; COMP_WORDS=(" + words + "); COMP_CWORD=" +
               std::to_string(cword) + "; _regolith_complete; echo \"${COMPREPLY[@]}\"'")
        .out;
  };
  EXPECT_NE(complete("regolith ma", 1).find("map"), std::string::npos);
  const auto map_words = complete("regolith map \"\"", 2);
  for (const char* w : {"get", "export", "watch", "reset"})
    EXPECT_NE(map_words.find(w), std::string::npos) << map_words;
  EXPECT_NE(complete("regolith map get --reg", 3).find("--region"), std::string::npos);
  EXPECT_EQ(complete("regolith map get --reg", 3).find("--format"), std::string::npos);
}

}  // namespace
}  // namespace regolith
