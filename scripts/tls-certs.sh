#!/usr/bin/env bash
# Generates the certificates of the TLS deployment (docs/rehearsal.md "TLS and access control"): a private CA,
# the sim's server certificate, and one client certificate per vehicle of the
# scenario and one for the operator (`hhma hcc`), each with a Zenoh client
# configuration that presents it. The router's access control
# (configs/zenoh/router-acl.json5, `hhma-sim --print-acl`) knows each client by
# its certificate's common name and lets it use only its own keys.
#
#   bash scripts/tls-certs.sh [--out DIR] [--config SCENARIO] [--sim HHMA_SIM] [HOST|IP ...]
#
# HOST/IP: the names the agents connect to (the sim host's address, as in
# `--connect tls/10.0.0.1:7447`); localhost and 127.0.0.1 are always included.
# SCENARIO (default configs/paper.toml): its vehicles get certificates, listed by
# `hhma-sim --print-vehicles` (HHMA_SIM: the binary; default: hhma-sim on PATH,
# else the newest build in $CARGO_TARGET_DIR, ~/.cache/hhma-target or target/).
# DIR defaults to configs/zenoh/certs (git-ignored). For each client NAME it
# writes NAME-cert.pem, NAME-key.pem and NAME.json5 (from
# configs/zenoh/client-tls.json5), NAME being the vehicle id with '/' as '-'
# (f0/uuv1 -> f0-uuv1; the certificate's common name stays `f0/uuv1`), or `hcc`.
#
# Run again to add hosts or vehicles: an existing CA in DIR is kept (certificates
# already handed out stay valid) and every other certificate is issued anew.
# Delete DIR for a new CA. The keys are written without a passphrase: keep DIR
# private, and copy to each host only what it needs (docs/rehearsal.md "TLS and access control").
#
# agent-cert.pem (common name hhma-agent) is the single shared certificate of the
# TLS-only example (router-tls.json5 / agent-tls.json5, no access control); the
# access-controlled router gives that name no permission at all.
set -euo pipefail
out="configs/zenoh/certs"
scenario="configs/paper.toml"
sim="${HHMA_SIM:-}"
hosts=()
while [[ $# -gt 0 ]]; do
    case "$1" in
        --out) out="$2"; shift 2 ;;
        --config) scenario="$2"; shift 2 ;;
        --sim) sim="$2"; shift 2 ;;
        -*) echo "error: unknown option $1 (see the header of $0)" >&2; exit 2 ;;
        *) hosts+=("$1"); shift ;;
    esac
done
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
template="$here/configs/zenoh/client-tls.json5"
command -v openssl >/dev/null || { echo "error: openssl not found" >&2; exit 1; }
if [[ -z "$sim" ]]; then
    if command -v hhma-sim >/dev/null; then
        sim="$(command -v hhma-sim)"
    else
        # The newest hhma-sim of the usual build directories.
        sim="$(ls -t "${CARGO_TARGET_DIR:-/nonexistent}"/{release,debug}/hhma-sim \
            "$HOME"/.cache/hhma-target/{release,debug}/hhma-sim \
            "$here"/target/{release,debug}/hhma-sim 2>/dev/null | head -n 1 || true)"
    fi
fi
[[ -n "$sim" && -x "$sim" ]] || {
    echo "error: hhma-sim not found: build the workspace (cargo build --workspace) or pass --sim BIN" >&2
    exit 1
}
vehicles="$("$sim" --print-vehicles --config "$scenario")" || {
    echo "error: $sim --print-vehicles --config $scenario failed" >&2
    exit 1
}
mkdir -p "$out"
chmod 700 "$out"
san="DNS:localhost,IP:127.0.0.1"
for h in "${hosts[@]}"; do
    if [[ "$h" =~ ^[0-9.]+$ || "$h" == *:* ]]; then san="$san,IP:$h"; else san="$san,DNS:$h"; fi
done
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; chmod 600 "$1"; }
if [[ -s "$out/ca.pem" && -s "$out/ca-key.pem" ]]; then
    echo "tls-certs: keeping the CA in $out"
else
    key "$out/ca-key.pem"
    openssl req -x509 -new -key "$out/ca-key.pem" -subj "/CN=hhma rehearsal CA" -days 825 \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$out/ca.pem"
fi
# sign NAME CN EXTENSIONS: a certificate NAME-cert.pem for NAME-key.pem, signed by the CA.
sign() {
    key "$out/$1-key.pem"
    # A '/' in -subj separates name components unless escaped.
    openssl req -new -key "$out/$1-key.pem" -subj "/CN=${2//\//\\/}" -out "$out/$1.csr"
    openssl x509 -req -in "$out/$1.csr" -CA "$out/ca.pem" -CAkey "$out/ca-key.pem" \
        -CAcreateserial -days 825 -extfile <(printf '%s\n' "$3") -out "$out/$1-cert.pem" 2>/dev/null
    rm -f "$out/$1.csr"
}
client_ext() {
    printf '%s\n' "basicConstraints=critical,CA:FALSE" "keyUsage=critical,digitalSignature" \
        "extendedKeyUsage=clientAuth"
}
sign sim "hhma-sim" "subjectAltName=$san
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth"
sign agent "hhma-agent" "subjectAltName=DNS:hhma-agent
$(client_ext)"
names=()
for cn in hcc $vehicles; do
    name="${cn//\//-}"
    sign "$name" "$cn" "$(client_ext)"
    # The client configuration presenting this certificate, its paths in DIR.
    sed -e "s|configs/zenoh/certs/|$out/|g" -e "s|NAME|$name|g" "$template" >"$out/$name.json5"
    names+=("$name")
done
rm -f "$out/ca.srl"
echo "tls-certs: wrote $out/: ca.pem, sim-{cert,key}.pem for $san, agent-{cert,key}.pem," \
    "and NAME-{cert,key}.pem + NAME.json5 for ${names[*]}"
