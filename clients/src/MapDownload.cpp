// RegolithClient::exportMap: the exported file and its sidecars, streamed to disk.
#include <cstdio>
#include <fstream>
#include <map>

#include "absl/strings/str_cat.h"
#include "regolith/clients/RegolithClient.h"

namespace regolith::clients {

absl::StatusOr<std::uint64_t> RegolithClient::exportMap(
    const v1::ExportMapRequest& request, const std::string& path,
    const std::function<void(std::uint64_t, std::uint64_t)>& on_progress, double timeout_s) {
  grpc::ClientContext ctx;
  authorize(ctx);
  if (!setup_error_.ok()) return setup_error_;
  ctx.set_deadline(deadlineIn(timeout_s));
  auto reader = stub_->ExportMap(&ctx, request);
  // The export, then any sidecars (each `path` + its suffix), each written as <file>.part and
  // renamed once the stream ended well.
  struct Incoming {
    std::string path;
    std::ofstream out;
    std::uint64_t received = 0, total = 0;
  };
  std::map<std::string, Incoming> files;  // by sidecar suffix; "" is the export itself
  const auto discard = [&] {
    for (auto& [suffix, f] : files) {
      f.out.close();
      std::remove((f.path + ".part").c_str());
    }
  };
  v1::FileChunk chunk;
  while (reader->Read(&chunk)) {
    auto [it, fresh] = files.try_emplace(chunk.sidecar_suffix());
    Incoming& f = it->second;
    if (fresh) {
      f.path = path + chunk.sidecar_suffix();
      f.out.open(f.path + ".part", std::ios::binary);
      if (!f.out) {
        ctx.TryCancel();
        discard();
        return absl::PermissionDeniedError(absl::StrCat(f.path, ": cannot write"));
      }
    }
    if (chunk.offset_bytes() == 0) f.total = chunk.total_size_bytes();
    if (chunk.offset_bytes() != f.received) {
      ctx.TryCancel();
      discard();
      return absl::DataLossError(absl::StrCat("export chunk of ", f.path, " at offset ",
                                              chunk.offset_bytes(), ", expected ", f.received));
    }
    f.out.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
    f.received += chunk.data().size();
    if (on_progress && chunk.sidecar_suffix().empty()) on_progress(f.received, f.total);
  }
  if (auto s = fromGrpc(reader->Finish()); !s.ok()) {
    discard();
    return s;
  }
  for (auto& [suffix, f] : files) {
    f.out.close();
    if (f.received != f.total) {
      discard();
      return absl::DataLossError(
          absl::StrCat(f.path, ": export ended at ", f.received, " of ", f.total, " bytes"));
    }
  }
  for (auto& [suffix, f] : files) std::rename((f.path + ".part").c_str(), f.path.c_str());
  const auto main = files.find("");
  return main == files.end() ? 0 : main->second.received;
}

}  // namespace regolith::clients
