# Regolith terrain advisory server (regolith.v1.TerrainAdvisor)
# Every option of the command line; flags given there override this file.

# host:port to listen on (port 0 picks a free one)
address: "127.0.0.1:50051"

# model bundle directory (from `regolith train`), or a bundle name in --model-dir
model: "m"

# model library: a directory of bundle directories, for ListModels / LoadModel
# model-dir:

# terrain class catalogue YAML (default: rock 0.3, sand 2.0)
# catalogue:

# write the bound port to this file once listening
# port-file:

# keep the map durable in DIR/map.sqlite (reloaded at start) and named snapshots in DIR/snapshots; without it the map lives in memory
# data-dir:

# geographic CRS of the body for the site frame
frame-body: "IAU_2015:49900"

# site origin latitude [deg]
frame-lat: 18.4447

# site origin longitude [deg]
frame-lon: 77.4508

# south-west corner x,y [m]
map-origin: [-60, -60]

# map width,height [m]
map-size: [120, 120]

# map cell size [m]
resolution: 0.5

# GeoTIFF prior (probability/<class> bands or a cost band, in the map's CRS)
# prior-map:

# prior mass relative to the uniform prior
prior-weight: 1

# threads classifying windows (each single-threaded)
inference-threads: 1

# windows per forward pass at most (windows of all streams share a pass)
max-batch-windows: 64

# windows waiting for inference at most; streams beyond wait (never drop)
max-queued-windows: 4096

# planning budget when a request leaves time_budget_s at 0 [s]
default-plan-seconds: 1

# on SIGTERM, time streams get to finish before they are cancelled [s]
shutdown-grace: 5

# text or json (one JSON object per line)
log-format: "text"

# debug, info, warning or error
log-level: "info"

# YAML of hashed bearer tokens with roles (see server/include/.../Auth.h); without it every client is trusted
# tokens:

# concurrent telemetry streams per token unless its entry says (0: no limit)
max-streams-per-token: 16

# concurrent telemetry streams in all
max-streams: 2048

# largest message a client may send (chunks, requests) [bytes]
max-message-bytes: 4194304

# largest GetMap / ExportMap region [cells]
max-region-cells: 67108864

# longest planning budget one request may ask for [s]
max-plan-seconds: 60

# server certificate chain (PEM): serve TLS only
# tls-cert:

# the certificate's private key (PEM)
# tls-key:

# CA (PEM) whose client certificates are required (mutual TLS)
# tls-client-ca:

