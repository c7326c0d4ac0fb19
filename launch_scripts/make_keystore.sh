#!/usr/bin/env bash
# Makes a DDS Security keystore for one scenario with the openssl CLI (docs/security.md):
#   launch_scripts/make_keystore.sh [--domain D] [--days N] [--force] AGENTS KEYSTORE_DIR
# AGENTS: a scenario file (its agent ids), a count N (ids 1..N), or ids "1,2,5" / "1 2 5".
#
# Writes the sros2 layout, so the nodes find their credentials with
#   ROS_SECURITY_ENABLE=true ROS_SECURITY_KEYSTORE=KEYSTORE_DIR
# (each node's enclave defaults to its name, /world or /agent_<id>):
#   KEYSTORE_DIR/private/ca.key.pem            the CA's key: keep it off the robots
#   KEYSTORE_DIR/public/ca.cert.pem            one CA, both identity CA and permissions CA
#   KEYSTORE_DIR/enclaves/governance.{xml,p7s} encrypt everything, no unauthenticated participants
#   KEYSTORE_DIR/enclaves/<node>/              identity_ca.cert.pem cert.pem key.pem
#                                              permissions_ca.cert.pem governance.p7s
#                                              permissions.{xml,p7s}
# Governance: authentication required, discovery, liveliness, every RTPS message and every
# submessage (metadata_protection_kind, which covers the serialized data) encrypted and
# authenticated with AES-GCM. data_protection_kind (a second, end-to-end encryption of the payload
# alone) is NONE: with RustDDS 0.15.1 it broke every run of the nodes (no sample ever decrypted,
# docs/security.md, "Limits").
# One enclave per node: /world, /agent_<id> and /monitor. Each permissions document grants exactly the DDS
# topics that node creates (deny by default); an agent may publish only its own wrench,
# gradient_terms and status (and its terms into the other agents' incoming_terms). Keys are unencrypted PKCS#8 files (RustDDS 0.15 reads no other).
# --domain D: valid on ROS domain D only (default: any domain, 0..232). --days: validity (3650).
set -euo pipefail

domain=""; days=3650; force=0
while [ $# -gt 0 ]; do
  case "$1" in
    --domain) domain="$2"; shift 2 ;;
    --days) days="$2"; shift 2 ;;
    --force) force=1; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | grep '^#' | sed 's/^# \{0,1\}//'; exit 0 ;;
    --*) echo "make_keystore.sh: unknown option $1" >&2; exit 2 ;;
    *) break ;;
  esac
done
if [ $# -ne 2 ]; then
  echo "usage: $0 [--domain D] [--days N] [--force] SCENARIO.yaml|COUNT|ID,ID,... KEYSTORE_DIR" >&2
  exit 2
fi
agents="$1"; ks="$2"
command -v openssl >/dev/null || { echo "make_keystore.sh: openssl not found (apt-get install openssl)" >&2; exit 2; }

if [ -f "$agents" ]; then
  # The agent ids of the scenario: `- id: N` entries of its `agents:` list (as agents.sh).
  ids="$(sed -n '/^agents:/,/^[a-z_]*:/ s/^ *- *{\{0,1\} *id: *\([0-9][0-9]*\).*/\1/p' "$agents" | tr '\n' ' ')"
elif [[ "$agents" =~ ^[0-9]+$ ]]; then
  ids="$(seq 1 "$agents" | tr '\n' ' ')"
else
  ids="$(echo "$agents" | tr ',' ' ')"
fi
for id in $ids; do
  [[ "$id" =~ ^[0-9]+$ ]] || { echo "make_keystore.sh: bad agent id '$id' in '$agents'" >&2; exit 2; }
done
[ -n "${ids// /}" ] || { echo "make_keystore.sh: no agent ids in '$agents'" >&2; exit 2; }
if [ -n "$domain" ] && ! { [[ "$domain" =~ ^[0-9]+$ ]] && [ "$domain" -le 232 ]; }; then
  echo "make_keystore.sh: --domain $domain is not a ROS domain id (0..232)" >&2; exit 2
fi
if [ -e "$ks" ] && [ -n "$(ls -A "$ks" 2>/dev/null)" ]; then
  if [ "$force" = 1 ]; then rm -rf "$ks"; else
    echo "make_keystore.sh: $ks exists and is not empty (a new CA would invalidate it): use --force to replace it" >&2
    exit 2
  fi
fi

if [ -n "$domain" ]; then
  domains="<domains><id>$domain</id></domains>"
else
  domains="<domains><id_range><min>0</min><max>232</max></id_range></domains>"
fi
org="Formation Scenario"
mkdir -p "$ks/private" "$ks/public" "$ks/enclaves"
chmod 700 "$ks/private"
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
q() { "$@" 2>"$tmp/err" || { cat "$tmp/err" >&2; echo "make_keystore.sh: failed: $*" >&2; exit 1; }; }

# The CA (ECDSA P-256, what RustDDS's builtin PKI-DH plugin uses).
q openssl ecparam -name prime256v1 -out "$tmp/ec.pem"
q openssl req -x509 -newkey "param:$tmp/ec.pem" -nodes -keyout "$ks/private/ca.key.pem" \
  -out "$ks/public/ca.cert.pem" -days "$days" -subj "/O=$org/CN=formation_ca"
chmod 600 "$ks/private/ca.key.pem"
cp "$ks/public/ca.cert.pem" "$ks/public/identity_ca.cert.pem"
cp "$ks/public/ca.cert.pem" "$ks/public/permissions_ca.cert.pem"
sign() { q openssl smime -sign -in "$1" -text -out "$2" -signer "$ks/public/ca.cert.pem" -inkey "$ks/private/ca.key.pem"; }

cat >"$ks/enclaves/governance.xml" <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      $domains
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>ENCRYPT</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>NONE</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
sign "$ks/enclaves/governance.xml" "$ks/enclaves/governance.p7s"

# From yesterday, so that a host whose clock is a little behind still accepts the grants.
not_before="$(date -u -d "-1 day" +%Y-%m-%dT%H:%M:%S)"
not_after="$(date -u -d "+$days days" +%Y-%m-%dT%H:%M:%S)"
topics() { for t in "$@"; do printf '<topic>%s</topic>' "$t"; done; }
# The parameter services of node PREFIX (ros_shell/src/params.rs, ros2-client's "Enhanced"
# mapping): requests rq/<node>/<service>Request, replies rr/<node>/<service>Reply.
services() {
  for s in list_parameters get_parameters get_parameter_types describe_parameters \
    set_parameters set_parameters_atomically; do echo "$1/${s}$2"; done
}
# What ros2-client creates in every participant: the graph topic, rosout, parameter events.
common_pub=(ros_discovery_info rt/rosout rt/parameter_events)
common_sub=(ros_discovery_info rt/parameter_events)

# enclave NAME "PUBLISH TOPICS" "SUBSCRIBE TOPICS"
enclave() {
  local name="$1" pub="$2" sub="$3" d="$ks/enclaves/$1"
  mkdir -p "$d"
  # The node's key: unencrypted PKCS#8 (`BEGIN PRIVATE KEY`).
  q openssl req -newkey "param:$tmp/ec.pem" -nodes -keyout "$tmp/key.pem" -out "$tmp/req.pem" \
    -subj "/O=$org/CN=$name"
  q openssl pkcs8 -topk8 -nocrypt -in "$tmp/key.pem" -out "$d/key.pem"
  chmod 600 "$d/key.pem"
  q openssl x509 -req -days "$days" -in "$tmp/req.pem" -CA "$ks/public/ca.cert.pem" \
    -CAkey "$ks/private/ca.key.pem" -set_serial "0x$(openssl rand -hex 8)" -out "$d/cert.pem"
  cp "$ks/public/identity_ca.cert.pem" "$ks/public/permissions_ca.cert.pem" "$d/"
  cp "$ks/enclaves/governance.p7s" "$d/"
  # shellcheck disable=SC2086 # word splitting of the topic lists is intended
  cat >"$d/permissions.xml" <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="/$name">
      <subject_name>CN=$name,O=$org</subject_name>
      <validity><not_before>$not_before</not_before><not_after>$not_after</not_after></validity>
      <allow_rule>
        $domains
        <publish><topics>$(topics $pub)</topics></publish>
        <subscribe><topics>$(topics $sub)</topics></subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
  sign "$d/permissions.xml" "$d/permissions.p7s"
}

# /world (world_node/src/main.rs, viz.rs, record/src/node.rs for --record): publishes every
# state (/world/states, and /agent_<id>/state for tools) and odometry, /clock, /world/status,
# /tf, /world/markers, /diagnostics; reads every agent's wrench and status, the agents' safety
# reports, and (recording) gradient terms and its own tool topics.
pub="${common_pub[*]} rt/world/states rt/clock rt/world/status rt/tf rt/world/markers rt/diagnostics"
sub="${common_sub[*]} rt/tf rt/world/markers rt/diagnostics rt/safety_reports"
for id in $ids; do
  pub+=" rt/agent_$id/state rt/agent_$id/odom"
  sub+=" rt/agent_$id/wrench rt/agent_$id/status rt/agent_$id/gradient_terms"
done
pub+=" $(services rr/world Reply | tr '\n' ' ')"
sub+=" $(services rq/world Request | tr '\n' ' ')"
enclave world "$pub" "$sub"

# /agent_<id> (agent_node/src/main.rs): publishes its own gradient_terms, wrench and status, its
# term for each other agent t on t's inbox /agent_<t>/incoming_terms, and its safety report on
# the shared /safety_reports (the world takes each agent's report only from that agent's
# controller process); reads /world/states, /world/status, its own inbox
# /agent_<id>/incoming_terms, and every body's odometry (--state-source odometry: the same
# states /world/states carries). Nothing else: another agent's
# wrench, status or gradient_terms, /clock and every other world topic stay closed to it.
for id in $ids; do
  pub="${common_pub[*]} rt/agent_$id/gradient_terms rt/agent_$id/wrench rt/agent_$id/status rt/safety_reports"
  sub="${common_sub[*]} rt/world/states rt/world/status rt/agent_$id/incoming_terms"
  for j in $ids; do
    [ "$j" = "$id" ] || pub+=" rt/agent_$j/incoming_terms"
    sub+=" rt/agent_$j/odom"
  done
  pub+=" $(services "rr/agent_$id" Reply | tr '\n' ' ')"
  sub+=" $(services "rq/agent_$id" Request | tr '\n' ' ')"
  enclave "agent_$id" "$pub" "$sub"
done

# /monitor (monitor_node/src/main.rs; no parameter services): reads every body's odometry and
# every agent's wrench, publishes nothing of the run's (a judge, not a participant).
pub="${common_pub[*]}"
sub="${common_sub[*]}"
for id in $ids; do sub+=" rt/agent_$id/odom rt/agent_$id/wrench"; done
enclave monitor "$pub" "$sub"

echo "keystore $ks: CA, enclaves /world $(for id in $ids; do printf '/agent_%s ' "$id"; done)/monitor"
echo "run a node with: ROS_SECURITY_ENABLE=true ROS_SECURITY_KEYSTORE=$ks <node> ..."
