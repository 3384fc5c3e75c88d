#!/usr/bin/env bash
# Prints a new random bearer token and the tokens-file entry that admits it (the server stores
# only the SHA-256). Usage: scripts/make_token.sh NAME ROLE[,ROLE...] [MAX_STREAMS]
#   e.g. scripts/make_token.sh rover-7 rover 2 >> tokens.yaml.part
# Give the token to the client (its config file's `token:` or $REGOLITH_TOKEN), the entry to
# the server's --tokens file under `tokens:`.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 NAME ROLE[,ROLE...] [MAX_STREAMS]   (roles: rover, operator, admin)" >&2
  exit 2
fi
name=$1 roles=$2 max=${3:-}
token=$(openssl rand -hex 24)
hash=$(printf '%s' "$token" | sha256sum | cut -d' ' -f1)
echo "# token for $name (keep it secret): $token" >&2
echo "  - name: $name"
echo "    sha256: $hash"
echo "    roles: [${roles//,/, }]"
[ -n "$max" ] && echo "    max_streams: $max"
exit 0
