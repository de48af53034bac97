#!/usr/bin/env bash
# Generates the certificates the TLS example (configs/zenoh/*-tls.json5) reads:
# a private CA, a server certificate for the sim's router and one client
# certificate the agents share (mutual TLS: the router accepts only clients
# signed by this CA).
#
#   bash scripts/tls-certs.sh [--out DIR] [HOST|IP ...]
#
# HOST/IP: the names the agents connect to (the sim host's address, as in
# `--connect tls/10.0.0.1:7447`); localhost and 127.0.0.1 are always included.
# DIR defaults to configs/zenoh/certs (git-ignored). The keys are written
# without a passphrase: keep DIR private, copy ca.pem + agent-*.pem to the
# vehicle hosts and ca.pem + sim-*.pem to the sim host, and regenerate for a
# real deployment rather than reusing a test CA.
set -euo pipefail
out="configs/zenoh/certs"
if [[ "${1:-}" == "--out" ]]; then
    out="$2"
    shift 2
fi
command -v openssl >/dev/null || { echo "error: openssl not found" >&2; exit 1; }
mkdir -p "$out"
chmod 700 "$out"
san="DNS:localhost,IP:127.0.0.1"
for h in "$@"; do
    if [[ "$h" =~ ^[0-9.]+$ || "$h" == *:* ]]; then san="$san,IP:$h"; else san="$san,DNS:$h"; fi
done
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; chmod 600 "$1"; }
key "$out/ca-key.pem"
openssl req -x509 -new -key "$out/ca-key.pem" -subj "/CN=hhma rehearsal CA" -days 825 \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$out/ca.pem"
# sign NAME CN EXTENSIONS: a certificate NAME-cert.pem for NAME-key.pem, signed by the CA.
sign() {
    key "$out/$1-key.pem"
    openssl req -new -key "$out/$1-key.pem" -subj "/CN=$2" -out "$out/$1.csr"
    openssl x509 -req -in "$out/$1.csr" -CA "$out/ca.pem" -CAkey "$out/ca-key.pem" \
        -CAcreateserial -days 825 -extfile <(printf '%s\n' "$3") -out "$out/$1-cert.pem" 2>/dev/null
    rm -f "$out/$1.csr"
}
sign sim "hhma-sim" "subjectAltName=$san
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth"
sign agent "hhma-agent" "subjectAltName=DNS:hhma-agent
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=clientAuth"
rm -f "$out/ca.srl"
echo "tls-certs: wrote $out/{ca,sim-cert,sim-key,agent-cert,agent-key}.pem for $san"
