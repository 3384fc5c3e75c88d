#include "TelemetryStream.h"

#include "absl/strings/str_cat.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace regolith::server {

TelemetryStream::TelemetryStream(grpc::CallbackServerContext* context, StreamDependencies deps)
    : context_(context),
      deps_(std::move(deps)),
      session_(deps_.map_frame, deps_.limits, deps_.footprint) {
  deps_.metrics->streamOpened();
  Lock lock(mutex_);
  reading_ = true;
  StartRead(&read_buffer_);
}

void TelemetryStream::OnReadDone(bool ok) {
  Lock lock(mutex_);
  reading_ = false;
  if (!ok) {
    reads_done_ = true;  // the client half-closed (or went away: OnCancel says so)
    maybeFinish();
    return;
  }
  if (finished_) return;
  const std::uint64_t index = chunks_read_++;
  if (!grpc::SerializationTraits<v1::TelemetryChunk>::Deserialize(&read_buffer_, &chunk_).ok()) {
    return fail(absl::InvalidArgumentError(absl::StrCat(
        "chunk ", index, ": not a valid regolith.v1.TelemetryChunk (truncated or not protobuf)")));
  }
  absl::StatusOr<std::vector<CutWindow>> cut;
  try {
    cut = session_.ingest(chunk_, deps_.models->active());
  } catch (const std::bad_alloc&) {  // a limit missed something: end this stream, not the server
    cut = absl::ResourceExhaustedError(absl::StrCat("chunk ", index, ": out of memory"));
  }
  if (!cut.ok()) return fail(cut.status());
  if (!on_fleet_board_ && !session_.roverId().empty()) {
    deps_.fleet->streamOpened(session_.roverId());
    on_fleet_board_ = true;
  }
  deps_.metrics->samplesIngested(
      static_cast<std::uint64_t>(std::max(chunk_.imu_size(), chunk_.joints_size())));
  for (auto& c : *cut) {
    if (c.idle) {  // nothing to classify: answered in order with the windows around it
      completeIdleEstimate(*c.window.model, c.estimate);
      pending_.push_back({std::move(c.estimate), true, c.window.ready_at});
      continue;
    }
    pending_.push_back({std::move(c.estimate), false, c.window.ready_at});
    Pending* slot = &pending_.back();
    ++in_flight_;
    deps_.batcher->enqueue(std::move(c.window),
                           [this, slot](auto result) { onClassified(slot, std::move(result)); });
  }
  pumpWrites();  // idle estimates at the head of the queue are ready now
  maybeRead();
}

void TelemetryStream::onClassified(Pending* pending, absl::StatusOr<ClassifiedWindow> result) {
  Lock lock(mutex_);
  --in_flight_;
  if (!result.ok()) {
    fail(result.status());
  } else {
    completeEstimate(*result, pending->estimate);
    pending->ready = true;
    pumpWrites();
    maybeRead();
    maybeFinish();
  }
  releaseIfDone(lock);
}

void TelemetryStream::onRoom() {
  Lock lock(mutex_);
  waiting_for_room_ = false;
  maybeRead();
  releaseIfDone(lock);
}

void TelemetryStream::pumpWrites() {
  if (writing_ || finished_ || !error_.ok() || pending_.empty() || !pending_.front().ready) return;
  bool own_buffer = false;
  write_buffer_.Clear();  // the last write is done with it (OnWriteDone)
  const auto serialised = grpc::SerializationTraits<v1::TerrainEstimate>::Serialize(
      pending_.front().estimate, &write_buffer_, &own_buffer);
  if (!serialised.ok()) {
    return fail(absl::InternalError("an estimate could not be serialised"));
  }
  writing_ = true;
  StartWrite(&write_buffer_);
}

void TelemetryStream::OnWriteDone(bool ok) {
  Lock lock(mutex_);
  writing_ = false;
  if (!ok) {
    fail(absl::CancelledError("the client went away"));
    return;
  }
  deps_.metrics->windowAnswered(std::chrono::duration<double, std::milli>(
                                    std::chrono::steady_clock::now() - pending_.front().cut_at)
                                    .count(),
                                pending_.front().estimate.fused_cells() > 0);
  ++windows_written_;
  deps_.fleet->record(pending_.front().estimate);
  pending_.pop_front();
  pumpWrites();
  maybeRead();
  maybeFinish();
}

void TelemetryStream::maybeRead() {
  if (reading_ || reads_done_ || finished_ || !error_.ok() || waiting_for_room_) return;
  if (pending_.size() >= kMaxPendingEstimates) return;  // OnWriteDone reads on
  if (deps_.batcher->waitForRoom([this] { onRoom(); })) {
    waiting_for_room_ = true;
    return;
  }
  reading_ = true;
  StartRead(&read_buffer_);
}

void TelemetryStream::fail(absl::Status status) {
  if (error_.ok()) error_ = std::move(status);
  maybeFinish();
}

void TelemetryStream::maybeFinish() {
  if (finished_ || writing_) return;  // a write in flight finishes first (OnWriteDone)
  if (!error_.ok()) {
    finished_ = true;
    Finish(toGrpc(error_));
  } else if (reads_done_ && in_flight_ == 0 && pending_.empty()) {
    finished_ = true;
    Finish(grpc::Status::OK);
  }
}

void TelemetryStream::OnCancel() {
  Lock lock(mutex_);
  fail(absl::CancelledError("stream cancelled by the client"));
}

void TelemetryStream::OnDone() {
  Lock lock(mutex_);
  done_ = true;
  if (deps_.principal) --deps_.principal->open_streams;
  const bool failed = !error_.ok();
  deps_.metrics->streamClosed(failed);
  if (on_fleet_board_) deps_.fleet->streamClosed(session_.roverId());
  if (deps_.log) {
    deps_.log->log(
        failed ? LogLevel::kWarning : LogLevel::kInfo, "stream_closed",
        {{"rover", session_.roverId()},
         {"token", deps_.principal ? deps_.principal->name : std::string()},
         {"peer", context_->peer()},
         {"windows", windows_written_},
         {"seconds",
          std::chrono::duration<double>(std::chrono::steady_clock::now() - opened_).count()},
         {"status", failed ? absl::StatusCodeToString(error_.code()) : std::string("OK")},
         {"message", std::string(error_.message())}});
  }
  releaseIfDone(lock);
}

void TelemetryStream::releaseIfDone(Lock& lock) {
  const bool release = done_ && in_flight_ == 0 && !waiting_for_room_;
  lock.unlock();
  if (release) delete this;
}

namespace {

// A stream refused before it starts: finishes at once with the reason.
class RefusedStream final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  explicit RefusedStream(const absl::Status& status) { Finish(toGrpc(status)); }
  void OnDone() override { delete this; }
};

}  // namespace

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* TerrainAdvisorService::StreamTelemetry(
    grpc::CallbackServerContext* context) {
  auto who = admit(*context, Rpc::kStreamTelemetry);
  if (!who.ok()) return new RefusedStream(who.status());
  if (metrics_.activeStreams() >= static_cast<std::uint64_t>(options_.max_streams)) {
    return new RefusedStream(absl::ResourceExhaustedError(absl::StrCat(
        "this server already carries its limit of ", options_.max_streams, " streams")));
  }
  Principal* principal = *who;
  if (principal) {
    const int open = principal->open_streams.fetch_add(1);
    if (principal->max_streams > 0 && open >= principal->max_streams) {
      --principal->open_streams;
      return new RefusedStream(absl::ResourceExhaustedError(
          absl::StrCat("token '", principal->name, "' already has its limit of ",
                       principal->max_streams, " open streams")));
    }
  }
  const FootprintModel footprint{map_->geometry().resolution_m, map_->options().footprint_radius_m};
  return new TelemetryStream(
      context, {models_.get(), batcher_.get(), &metrics_, log_.get(), &fleet_, map_->frame().name(),
                principal, options_.stream, footprint});
}

}  // namespace regolith::server
