#!/usr/bin/env bash
# A development CA with a server certificate (for localhost / 127.0.0.1 and any names given)
# and a client certificate for mutual TLS. Not for flight: keys are unencrypted.
# Usage: scripts/make_dev_certs.sh OUT_DIR [DNS_NAME...]
# Then:  regolith-server --tls-cert OUT/server.crt --tls-key OUT/server.key [--tls-client-ca OUT/ca.crt]
#        regolith info --tls-ca OUT/ca.crt [--tls-cert OUT/client.crt --tls-key OUT/client.key]
set -euo pipefail
out=${1:?usage: $0 OUT_DIR [DNS_NAME...]}
shift
mkdir -p "$out"
cd "$out"
san="DNS:localhost,IP:127.0.0.1"
for n in "$@"; do san="$san,DNS:$n"; done
openssl req -x509 -newkey rsa:2048 -nodes -days 365 -subj "/CN=Regolith dev CA" \
  -keyout ca.key -out ca.crt 2>/dev/null
issue() {  # name subject extensions
  openssl req -newkey rsa:2048 -nodes -subj "$2" -keyout "$1.key" -out "$1.csr" 2>/dev/null
  openssl x509 -req -in "$1.csr" -CA ca.crt -CAkey ca.key -CAcreateserial -days 365 \
    -extfile <(printf '%s\n' "$3") -out "$1.crt" 2>/dev/null
  rm -f "$1.csr"
}
issue server "/CN=localhost" "subjectAltName=$san
extendedKeyUsage=serverAuth"
issue client "/CN=regolith-client" "extendedKeyUsage=clientAuth"
chmod 600 ./*.key
echo "wrote $(pwd)/{ca,server,client}.{crt,key} (server names: $san)"
