#!/usr/bin/env bash
# Makes what a TLS deployment needs: a certificate authority, a certificate for the learner,
# one per actor and one for an operator (all signed by the CA, mutual TLS), and the Zenoh
# configuration files that use them (`--zenoh-config`):
#   learner.json5      listens on tls/0.0.0.0:7447, asks every peer for a certificate of this
#                      CA, and limits each actor, by its certificate's common name (its id),
#                      to its own keys (access control below)
#   actor-<id>.json5   connects to tls/<learner host>:7447 with the actor's certificate
#   operator.json5     connects with the operator's certificate (may put `control`)
#
# Usage: deploy/make-certs.sh OUT_DIR [--group NAME] ACTOR_ID...
#   --group NAME also makes one certificate (common name NAME, files actor-NAME.*) that any
#   number of actors share, each under an id of its own: for the replicas of one compose
#   service, whose ids are known only when they start. Access control then holds them to
#   actor keys (no control, no run-wide keys) but not to one id each.
# Environment:
#   CSR_LEARNER_HOSTS  names and addresses the learner is reached at (subject alternative
#                      names of its certificate), comma-separated; default learner,localhost,127.0.0.1
#   CSR_LEARNER_CONNECT the endpoint actors connect to; default tls/<first of CSR_LEARNER_HOSTS>:7447
#   CSR_CERT_DIR       where the files will be when the processes read them (compose mounts
#                      them at /run/secrets); default OUT_DIR's absolute path
#   CSR_RUN_ID         the run id the access rules are written for; default * (any run)
set -euo pipefail
usage() { echo "usage: deploy/make-certs.sh OUT_DIR [--group NAME] ACTOR_ID..." >&2; exit 2; }
[[ $# -ge 2 ]] || usage
out="$1"
shift
group=""
if [[ "$1" == --group ]]; then
  [[ $# -ge 2 ]] || usage
  group="$2"
  shift 2
fi
[[ $# -ge 1 || -n "$group" ]] || usage
for id in "$@" $group; do
  if [[ ! "$id" =~ ^[A-Za-z0-9._-]{1,64}$ ]]; then
    echo "make-certs.sh: actor id '$id' is not letters, digits, '.', '_' or '-' (at most 64)" >&2
    exit 2
  fi
done
mkdir -p "$out"
out="$(cd "$out" && pwd)"
hosts="${CSR_LEARNER_HOSTS:-learner,localhost,127.0.0.1}"
first_host="${hosts%%,*}"
connect="${CSR_LEARNER_CONNECT:-tls/$first_host:7447}"
certs="${CSR_CERT_DIR:-$out}"
run="${CSR_RUN_ID:-*}"
days=825

san=""
IFS=',' read -ra names <<< "$hosts"
for name in "${names[@]}"; do
  if [[ "$name" =~ ^[0-9.]+$ || "$name" == *:* ]]; then san+="IP:$name,"; else san+="DNS:$name,"; fi
done
san="${san%,}"

# ECDSA P-256 keys in PKCS#8, as rustls (Zenoh's TLS) reads them.
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$out/$1.key" 2>/dev/null; }

key ca
openssl req -x509 -new -key "$out/ca.key" -sha256 -days "$days" -subj "/CN=csr-ca" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -out "$out/ca.pem"

# sign NAME CN SAN: a leaf certificate for both ends of a TLS link.
sign() {
  local name="$1" cn="$2" alt="$3" ext
  key "$name"
  ext="$(mktemp)"
  printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=%s\n' "$alt" > "$ext"
  openssl req -new -key "$out/$name.key" -subj "/CN=$cn" 2>/dev/null \
    | openssl x509 -req -CA "$out/ca.pem" -CAkey "$out/ca.key" -CAcreateserial -sha256 \
        -days "$days" -extfile "$ext" -out "$out/$name.pem" 2>/dev/null
  rm -f "$ext"
}

sign learner learner "$san"
sign operator operator "DNS:operator"
for id in "$@" $group; do sign "actor-$id" "$id" "DNS:$id"; done
rm -f "$out/ca.srl"
chmod 600 "$out"/*.key

# tls NAME: the transport section for a process holding NAME.pem / NAME.key.
tls() {
  cat <<JSON
  transport: {
    link: {
      tls: {
        root_ca_certificate: "$certs/ca.pem",
        enable_mtls: true,
        listen_certificate: "$certs/$1.pem",
        listen_private_key: "$certs/$1.key",
        connect_certificate: "$certs/$1.pem",
        connect_private_key: "$certs/$1.key",
      },
    },
  },
JSON
}

# The learner's access control: nothing is allowed but what a rule allows. Each actor may
# put on its own episodes, stats and evaluation-result keys, declare its own liveliness
# token, subscribe to the bundle, the control and evaluation requests and its own credit, and
# query the run info and the bundle; everything the learner sends to it may go out. The
# operator may do anything.
{
  echo "// Made by deploy/make-certs.sh for actors: $*${group:+ and the group $group}"
  echo "{"
  echo "  listen: { endpoints: [\"tls/0.0.0.0:7447\"] },"
  tls learner
  echo "  access_control: {"
  echo "    enabled: true,"
  echo "    default_permission: \"deny\","
  echo "    rules: ["
  echo "      { id: \"to-peers\", permission: \"allow\", flows: [\"egress\"],"
  echo "        messages: [\"put\", \"delete\", \"declare_subscriber\", \"query\", \"declare_queryable\", \"reply\", \"liveliness_token\", \"declare_liveliness_subscriber\", \"liveliness_query\"],"
  echo "        key_exprs: [\"csr/**\"] },"
  echo "      { id: \"operator\", permission: \"allow\", flows: [\"ingress\"],"
  echo "        messages: [\"put\", \"delete\", \"declare_subscriber\", \"query\", \"declare_queryable\", \"reply\", \"liveliness_token\", \"declare_liveliness_subscriber\", \"liveliness_query\"],"
  echo "        key_exprs: [\"csr/**\"] },"
  echo "      { id: \"actor-reads\", permission: \"allow\", flows: [\"ingress\"],"
  echo "        messages: [\"declare_subscriber\", \"query\"],"
  echo "        key_exprs: [\"csr/$run/run\", \"csr/$run/bundle\", \"csr/$run/control\", \"csr/$run/eval/request\"] },"
  echo "      { id: \"actor-watches-learner\", permission: \"allow\", flows: [\"ingress\"],"
  echo "        messages: [\"declare_liveliness_subscriber\", \"liveliness_query\"],"
  echo "        key_exprs: [\"csr/$run/alive/learner\"] },"
  # own NAME ID: NAME's rule for the keys of actor ID (`*`: of any actor).
  own() {
    echo "      { id: \"own-$1\", permission: \"allow\", flows: [\"ingress\"],"
    echo "        messages: [\"put\", \"declare_subscriber\", \"liveliness_token\"],"
    echo "        key_exprs: [\"csr/$run/episodes/$2\", \"csr/$run/stats/$2\", \"csr/$run/eval/result/$2\", \"csr/$run/credit/$2\", \"csr/$run/alive/actor/$2\"] },"
  }
  for id in "$@"; do own "$id" "$id"; done
  [[ -z "$group" ]] || own "$group" "*"
  echo "    ],"
  echo "    subjects: ["
  echo "      { id: \"operator\", cert_common_names: [\"operator\"] },"
  for id in "$@" $group; do echo "      { id: \"$id\", cert_common_names: [\"$id\"] },"; done
  echo "    ],"
  echo "    policies: ["
  echo "      { rules: [\"to-peers\", \"operator\"], subjects: [\"operator\"] },"
  for id in "$@" $group; do
    echo "      { rules: [\"to-peers\", \"actor-reads\", \"actor-watches-learner\", \"own-$id\"], subjects: [\"$id\"] },"
  done
  echo "    ],"
  echo "  },"
  echo "}"
} > "$out/learner.json5"

for id in "$@" $group operator; do
  name="actor-$id"
  [[ "$id" == operator ]] && name=operator
  {
    echo "// Made by deploy/make-certs.sh: $name connects to the learner over mutual TLS."
    echo "{"
    echo "  connect: { endpoints: [\"$connect\"] },"
    tls "$name"
    echo "}"
  } > "$out/$name.json5"
done
echo "made a CA, certificates and Zenoh configs for the learner, the operator, $# actors${group:+ and the group $group} in $out"
