#!/usr/bin/env bash
# Two "hosts" on one machine: network namespaces <name>-a (plant, 10.231.0.1) and <name>-b
# (controller, 10.231.0.2) joined by a veth pair. Each namespace has only its loopback and its
# end of the veth, so DDS discovery and data go over that link only (multicast discovery routed
# onto the veth, ROS_STATIC_PEERS as well, UDPv4 only: no shared-memory shortcut).
#
#   scripts/twohost.sh up [NAME]              create (idempotent: recreates a half-made setup)
#   scripts/twohost.sh down [NAME]            delete (idempotent)
#   scripts/twohost.sh exec a|b [NAME] CMD... run CMD in a namespace with the DDS environment
#   scripts/twohost.sh run [NAME] [DELAY_MS] [DURATION_S] [OUT_JSON]
#       up, plant in a, controller in b (through the fault injector adding DELAY_MS to every
#       command when > 0), the probe in a; prints the figures as JSON; always tears down.
#
# NAME defaults to dz2h; at most 10 characters (interface names are limited to 15). Needs root
# (or CAP_NET_ADMIN + CAP_SYS_ADMIN). ROS_DOMAIN_ID is taken from the environment (default 0).
# netem is not used: this kernel has no sch_netem, so the delay is the injector's.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
PY=${DZ_PYTHON:-$ROOT/.venv/bin/python}
ADDR_A=10.231.0.1
ADDR_B=10.231.0.2

_names() {
    NAME=${1:-dz2h}
    if [[ ${#NAME} -gt 10 || ! $NAME =~ ^[A-Za-z0-9_]+$ ]]; then
        echo "twohost: NAME must be 1-10 letters, digits or _, got '$NAME'" >&2
        exit 2
    fi
    NS_A=$NAME-a
    NS_B=$NAME-b
    IF_A=${NAME}va
    IF_B=${NAME}vb
}

_exists() { ip netns list | awk '{print $1}' | grep -qx "$1"; }

down() {
    _names "${1:-}"
    for ns in "$NS_A" "$NS_B"; do
        if _exists "$ns"; then
            # Processes still inside would keep the namespace's network alive: end them.
            for pid in $(ip netns pids "$ns" 2>/dev/null); do
                kill -TERM "$pid" 2>/dev/null || true
            done
            sleep 0.2
            for pid in $(ip netns pids "$ns" 2>/dev/null); do
                kill -KILL "$pid" 2>/dev/null || true
            done
            ip netns del "$ns"
        fi
    done
    ip link del "$IF_A" 2>/dev/null || true  # a veth left in the root namespace by a failed up
}

up() {
    _names "${1:-}"
    if _exists "$NS_A" && _exists "$NS_B" \
        && ip -n "$NS_A" -br addr show "$IF_A" 2>/dev/null | grep -q "$ADDR_A"; then
        return 0  # already up
    fi
    down "$NAME"
    ip netns add "$NS_A"
    ip netns add "$NS_B"
    ip link add "$IF_A" netns "$NS_A" type veth peer name "$IF_B" netns "$NS_B"
    for side in A B; do
        ns_var=NS_$side; if_var=IF_$side; addr_var=ADDR_$side
        ns=${!ns_var}; ifc=${!if_var}; addr=${!addr_var}
        ip -n "$ns" link set lo up
        ip -n "$ns" addr add "$addr/24" dev "$ifc"
        ip -n "$ns" link set "$ifc" up
        ip -n "$ns" route add 224.0.0.0/4 dev "$ifc"  # DDS multicast discovery onto the link
    done
}

ns_exec() {
    local side=$1; shift
    _names "${1:-}"; shift || true
    local ns peer
    if [[ $side == a ]]; then ns=$NS_A; peer=$ADDR_B; else ns=$NS_B; peer=$ADDR_A; fi
    exec ip netns exec "$ns" env PYTHONPATH="$ROOT" ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}" \
        ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET ROS_STATIC_PEERS="$peer" \
        FASTDDS_BUILTIN_TRANSPORTS=UDPv4 RMW_IMPLEMENTATION=rmw_fastrtps_cpp "$@"
}

run() {
    _names "${1:-}"
    local delay=${2:-0} duration=${3:-5} out=${4:-}
    # Globals: the EXIT trap runs after this function has returned.
    WORK=$(mktemp -d /tmp/dz-twohost-XXXXXX)
    PIDS=()
    cleanup() {
        for pid in "${PIDS[@]}"; do kill -INT "$pid" 2>/dev/null || true; done
        sleep 1
        for pid in "${PIDS[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
        down "$NAME"
        rm -rf "$WORK"
    }
    trap cleanup EXIT
    up "$NAME"
    "$PY" - "$WORK/params.yaml" "$duration" "$delay" <<'EOF'
import sys
from dz_control.ros.compose import write_params_file
from dz_control.scenario import load_scenario
s = load_scenario('pmsm')
# The realtime design (dz_plant/rt.py): both nodes on one CPU under SCHED_FIFO, the plant
# waiting for its controller (and the probe). A command delayed by DELAY_MS on the link is
# still fresh: max_command_age covers the delay (2 samples per ms at 2 kHz) plus 4.
delay_ms = float(sys.argv[3])
s['plant'].update(clock_mode='realtime', duration_s=float(sys.argv[2]), min_subscribers=2,
                  wait_for_commander=True, max_command_age=4 + int(round(2 * delay_ms)))
s['controller'].update(clock_mode='realtime', busy_poll_s=0.0)
write_params_file(__import__('pathlib').Path(sys.argv[1]), s)
EOF
    local remap=()
    # "$0 exec" execs into ip netns exec, which execs the program: $! is the node's pid.
    if awk "BEGIN { exit !($delay > 0) }"; then
        remap=(-r drive/command:=drive/command_raw)
        "$0" exec b "$NAME" "$PY" -m dz_control.ros.fault_injector --ros-args -p delay_rate:=1.0 \
            -p "delay_ms:=$delay" >"$WORK/injector.log" 2>&1 &
        PIDS+=($!)
    fi
    "$0" exec b "$NAME" "$PY" -m dz_control.ros.controller_node --ros-args --params-file \
        "$WORK/params.yaml" "${remap[@]}" >"$WORK/controller.log" 2>&1 &
    PIDS+=($!)
    "$0" exec a "$NAME" "$PY" -m dz_plant.ros.plant_node --ros-args --params-file \
        "$WORK/params.yaml" >"$WORK/plant.log" 2>&1 &
    PIDS+=($!)
    local probe_out=${out:-$WORK/figures.json}
    if ! "$0" exec a "$NAME" "$PY" "$ROOT/scripts/twohost_probe.py" --duration "$duration" \
        --delay-ms "$delay" --out "$probe_out"; then
        echo "twohost: probe failed; plant log:" >&2; tail -5 "$WORK/plant.log" >&2
        echo "controller log:" >&2; tail -5 "$WORK/controller.log" >&2
        exit 1
    fi
    cat "$probe_out"
}

cmd=${1:-}
shift || true
case $cmd in
    up) up "$@" ;;
    down) down "$@" ;;
    exec) ns_exec "$@" ;;
    run) run "$@" ;;
    *) sed -n '2,17p' "$0" >&2; exit 2 ;;
esac
