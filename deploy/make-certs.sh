#!/usr/bin/env bash
# Makes what a TLS deployment needs: a certificate authority, a certificate for the learner,
# one per actor and one for an operator (all signed by the CA, mutual TLS), and the Zenoh
# configuration files that use them (`--zenoh-config`):
#   learner.json5      listens on tls/0.0.0.0:7447, asks every peer for a certificate of this
#                      CA, and limits each actor, by its certificate's common name (its id),
#                      to its own keys (access control below)
#   actor-<id>.json5   connects to tls/<learner host>:7447 with the actor's certificate
#   operator.json5     connects with the operator's certificate (may put `control`)
# With CSR_ROUTER_HOSTS set, for a run whose actors reach it through a router (`csr router`):
#   router.json5       listens on tls/0.0.0.0:7447 and holds the access control above, with
#                      the learner (by its certificate) allowed everything the operator is
#   learner.json5      connects to tls/<first router host>:7447 as a client (no listening)
#   actor-<id>.json5, operator.json5 connect to the router as clients
#
# Usage: deploy/make-certs.sh OUT_DIR [--replicas N] ACTOR_ID...
#   --replicas N also makes N actors for docker compose, ids compose-1 ... compose-N, each
#   with a certificate of its own (so access control holds each to its own id), and
#   OUT_DIR/compose-actors.yaml, a compose file with one service per replica (actor-1 ...
#   actor-N) to add to deploy/compose.yaml or deploy/compose-router.yaml:
#     docker-compose -f deploy/compose.yaml -f deploy/certs/compose-actors.yaml up
# Environment:
#   CSR_LEARNER_HOSTS  names and addresses the learner is reached at (subject alternative
#                      names of its certificate), comma-separated; default learner,localhost,127.0.0.1
#   CSR_LEARNER_CONNECT the endpoint actors connect to; default tls/<first of CSR_LEARNER_HOSTS>:7447
#   CSR_CERT_DIR       where the files will be when the processes read them (compose mounts
#                      them at /run/secrets); default OUT_DIR's absolute path
#   CSR_RUN_ID         the run id the access rules are written for; default * (any run)
#   CSR_ROUTER_HOSTS   names and addresses of the router (its certificate's subject
#                      alternative names), comma-separated; unset: no router, actors connect
#                      to the learner
set -euo pipefail
usage() { echo "usage: deploy/make-certs.sh OUT_DIR [--replicas N] ACTOR_ID..." >&2; exit 2; }
[[ $# -ge 2 ]] || usage
out="$1"
shift
replicas=0
if [[ "$1" == --replicas ]]; then
  if [[ $# -lt 2 || ! "$2" =~ ^[1-9][0-9]?$ ]]; then
    echo "make-certs.sh: --replicas takes a number of actors from 1 to 99, not '${2:-}'" >&2
    exit 2
  fi
  replicas="$2"
  shift 2
fi
[[ $# -ge 1 || "$replicas" -gt 0 ]] || usage
ids=("$@")
for ((k = 1; k <= replicas; k++)); do ids+=("compose-$k"); done
declare -A seen=()
for id in "${ids[@]}"; do
  if [[ ! "$id" =~ ^[A-Za-z0-9._-]{1,64}$ ]]; then
    echo "make-certs.sh: actor id '$id' is not letters, digits, '.', '_' or '-' (at most 64)" >&2
    exit 2
  fi
  if [[ -n "${seen[$id]:-}" ]]; then
    echo "make-certs.sh: actor id '$id' is given twice (--replicas makes compose-1 ... compose-N)" >&2
    exit 2
  fi
  seen[$id]=1
done
mkdir -p "$out"
out="$(cd "$out" && pwd)"
hosts="${CSR_LEARNER_HOSTS:-learner,localhost,127.0.0.1}"
router_hosts="${CSR_ROUTER_HOSTS:-}"
first_host="${hosts%%,*}"
[[ -z "$router_hosts" ]] || first_host="${router_hosts%%,*}"
connect="${CSR_LEARNER_CONNECT:-tls/$first_host:7447}"
certs="${CSR_CERT_DIR:-$out}"
run="${CSR_RUN_ID:-*}"
days=825

# san HOSTS: the subject alternative names of a comma-separated list of names and addresses.
san() {
  local names name list=""
  IFS=',' read -ra names <<< "$1"
  for name in "${names[@]}"; do
    if [[ "$name" =~ ^[0-9.]+$ || "$name" == *:* ]]; then list+="IP:$name,"; else list+="DNS:$name,"; fi
  done
  echo "${list%,}"
}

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

sign learner learner "$(san "$hosts")"
[[ -z "$router_hosts" ]] || sign router router "$(san "$router_hosts")"
sign operator operator "DNS:operator"
for id in "${ids[@]}"; do sign "actor-$id" "$id" "DNS:$id"; done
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

# The access control of the process actors connect to (the learner, or the router): nothing
# is allowed but what a rule allows. Each actor may put on its own episodes, stats and
# evaluation-result keys, declare its own liveliness token, subscribe to the bundle, the
# control and evaluation requests and its own credit (never put on it: credit comes from the
# learner alone), query the run info, and say hello (a query) only on its own hello key;
# everything sent to it may go out. The operator may do anything, and so may the learner
# where a router holds these rules (access_control learner).
access_control() {
  local trusted="operator" id
  [[ "${1:-}" != learner ]] || trusted="operator\", \"learner"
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
  echo "        messages: [\"declare_subscriber\"],"
  echo "        key_exprs: [\"csr/$run/bundle\", \"csr/$run/control\", \"csr/$run/eval/request\"] },"
  echo "      { id: \"actor-asks-run\", permission: \"allow\", flows: [\"ingress\"],"
  echo "        messages: [\"query\"], key_exprs: [\"csr/$run/run\"] },"
  echo "      { id: \"actor-watches-learner\", permission: \"allow\", flows: [\"ingress\"],"
  echo "        messages: [\"declare_liveliness_subscriber\", \"liveliness_query\"],"
  echo "        key_exprs: [\"csr/$run/alive/learner\"] },"
  for id in "${ids[@]}"; do own "$id"; done
  echo "    ],"
  echo "    subjects: ["
  echo "      { id: \"operator\", cert_common_names: [\"$trusted\"] },"
  for id in "${ids[@]}"; do echo "      { id: \"$id\", cert_common_names: [\"$id\"] },"; done
  echo "    ],"
  echo "    policies: ["
  echo "      { rules: [\"to-peers\", \"operator\"], subjects: [\"operator\"] },"
  for id in "${ids[@]}"; do
    echo "      { rules: [\"to-peers\", \"actor-reads\", \"actor-asks-run\", \"actor-watches-learner\", \"own-$id\", \"credit-$id\", \"hello-$id\"], subjects: [\"$id\"] },"
  done
  echo "    ],"
  echo "  },"
}
# own ID: the rules for actor ID's own keys.
own() {
  echo "      { id: \"own-$1\", permission: \"allow\", flows: [\"ingress\"],"
  echo "        messages: [\"put\", \"declare_subscriber\", \"liveliness_token\"],"
  echo "        key_exprs: [\"csr/$run/episodes/$1\", \"csr/$run/stats/$1\", \"csr/$run/eval/result/$1\", \"csr/$run/alive/actor/$1\"] },"
  echo "      { id: \"credit-$1\", permission: \"allow\", flows: [\"ingress\"],"
  echo "        messages: [\"declare_subscriber\"], key_exprs: [\"csr/$run/credit/$1\"] },"
  echo "      { id: \"hello-$1\", permission: \"allow\", flows: [\"ingress\"],"
  echo "        messages: [\"query\"], key_exprs: [\"csr/$run/hello/$1\"] },"
}
# Where a router is, everything else connects to it as a client.
mode=""
upstream=learner
[[ -z "$router_hosts" ]] || { mode='  mode: "client",'; upstream=router; }

if [[ -z "$router_hosts" ]]; then
  {
    echo "// Made by deploy/make-certs.sh for actors: ${ids[*]}"
    echo "{"
    echo "  listen: { endpoints: [\"tls/0.0.0.0:7447\"] },"
    tls learner
    access_control
    echo "}"
  } > "$out/learner.json5"
else
  {
    echo "// Made by deploy/make-certs.sh: the router (csr router) actors and the learner connect to,"
    echo "// with the access control for actors: ${ids[*]}"
    echo "{"
    echo "  listen: { endpoints: [\"tls/0.0.0.0:7447\"] },"
    tls router
    access_control learner
    echo "}"
  } > "$out/router.json5"
  {
    echo "// Made by deploy/make-certs.sh: the learner connects to the router over mutual TLS."
    echo "{"
    echo "$mode"
    echo "  connect: { endpoints: [\"$connect\"] },"
    tls learner
    echo "}"
  } > "$out/learner.json5"
fi

for id in "${ids[@]}" operator; do
  name="actor-$id"
  [[ "$id" == operator ]] && name=operator
  {
    echo "// Made by deploy/make-certs.sh: $name connects to the $upstream over mutual TLS."
    echo "{"
    [[ -z "$mode" ]] || echo "$mode"
    echo "  connect: { endpoints: [\"$connect\"] },"
    tls "$name"
    echo "}"
  } > "$out/$name.json5"
done
# compose-actors.yaml: one compose service per replica, each with its own certificate and id
# (on the router's `frontend` network where a router is). Paths in it are read, as in the file
# it is added to, relative to deploy/.
if [[ "$replicas" -gt 0 ]]; then
  {
    echo "# Made by deploy/make-certs.sh: $replicas actors, each with a certificate of its own, for"
    echo "#   docker-compose -f deploy/${router_hosts:+compose-router.yaml}${router_hosts:-compose.yaml} -f $out/compose-actors.yaml up"
    echo "services:"
    for ((k = 1; k <= replicas; k++)); do
      config="/run/secrets/actor-compose-$k.json5"
      echo "  actor-$k:"
      echo "    image: \${CSR_IMAGE:-csr:latest}"
      echo "    command: [\"actor\", \"--run-id\", \"compose\", \"--id\", \"compose-$k\", \"--zenoh-config\", \"$config\"]"
      [[ -z "$router_hosts" ]] || echo "    networks: [frontend]"
      echo "    secrets: [{source: ca.pem}, {source: actor-compose-$k.pem}, {source: actor-compose-$k.key}, {source: actor-compose-$k.json5}]"
      echo "    depends_on:"
      echo "      learner: {condition: service_healthy}"
      echo "    restart: unless-stopped"
      echo "    healthcheck:"
      echo "      test: [\"CMD\", \"/usr/local/bin/csr\", \"probe\", \"--run-id\", \"compose\", \"--timeout\", \"5\", \"--zenoh-config\", \"$config\"]"
      echo "      interval: 15s"
      echo "      timeout: 10s"
      echo "      retries: 3"
    done
    echo "secrets:"
    for ((k = 1; k <= replicas; k++)); do
      for file in pem key json5; do
        echo "  actor-compose-$k.$file: {file: \"\${CSR_CERTS:-./certs}/actor-compose-$k.$file\"}"
      done
    done
  } > "$out/compose-actors.yaml"
fi
echo "made a CA, certificates and Zenoh configs for the learner,${router_hosts:+ the router,} the operator and ${#ids[@]} actors (${ids[*]}) in $out"
