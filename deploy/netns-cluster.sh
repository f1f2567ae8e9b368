#!/usr/bin/env bash
# A cluster of separate hosts on one Linux machine: network namespaces joined
# by a bridge, every node's link shaped with tc (tbf for the rate, netem for
# the latency). Needs root and iproute2.
#
#   deploy/netns-cluster.sh up N [--rate 100mbit] [--delay 0.2ms] [--slots 1]
#                                [--hostfile FILE]
#   deploy/netns-cluster.sh rate RATE     reshape every link of the running cluster
#   deploy/netns-cluster.sh down          remove everything `up` made (idempotent)
#   deploy/netns-cluster.sh status        the namespaces, addresses and qdiscs
#   deploy/netns-cluster.sh ns HOST       the namespace of a node address or name
#   deploy/netns-cluster.sh exec HOST CMD...   run CMD in that namespace, MPI pinned
#                                         to the node link (libfabric TCP on nprc0)
#
# `up N` makes namespaces NAME-n0 .. NAME-n{N-1} (the nodes, addresses
# SUBNET.11 ..), NAME-client (SUBNET.250: where clients run) and NAME-sw (the
# switch: a bridge with one port per node). Nothing is added to the root
# namespace: the veth pairs are created inside the namespaces, the /24 exists
# only there and no namespace has a route out, so traffic cannot leave them.
# Each node's link is shaped in both directions (its own egress and the
# switch port's egress) to RATE. --delay DELAY (default none) adds netem
# latency once, on the sender's side, so the one-way latency between two nodes
# is DELAY; it needs the kernel's netem qdisc (sch_netem), which some kernels
# lack: then `up --delay` fails and says so. `up` replaces a cluster
# of the same name. `down` also kills what still runs inside the namespaces
# (so their interfaces really go), e.g. after a crash.
#
# Environment: NPRC_NAME (default nprc; must start with "nprc"),
# NPRC_SUBNET (first three octets, default 10.213.14).
# The hostfile (default /run/NAME/hostfile) lists the nodes' addresses as
# "ADDRESS:SLOTS" for mpiexec -f; deploy/netns-ssh.sh is the ssh stand-in
# that Hydra's launcher runs (see docs/deploy.md).
set -Eeuo pipefail

name=${NPRC_NAME:-nprc}
subnet=${NPRC_SUBNET:-10.213.14}
if [[ ! $name =~ ^nprc[a-z0-9]{0,6}$ ]]; then
    echo "$0: NPRC_NAME must be 'nprc' plus up to 6 of [a-z0-9], got '$name'" >&2
    exit 2
fi
if [[ ! $subnet =~ ^10\.[0-9]{1,3}\.[0-9]{1,3}$ ]]; then
    echo "$0: NPRC_SUBNET must be three octets of 10.0.0.0/8 (e.g. 10.213.14), got '$subnet'" >&2
    exit 2
fi
state=/run/$name
# Interface names: the same in every namespace (each has its own set).
node_if=nprc0
bridge=nprc-br

usage() {
    echo "usage: $0 up N [--rate RATE] [--delay DELAY] [--slots K] [--hostfile FILE] | rate RATE | down | status | ns HOST | exec HOST CMD..." >&2
    exit 2
}

# Our namespaces, and only ours: NAME-sw, NAME-client, NAME-n<digits>.
our_namespaces() {
    ip netns list | awk '{print $1}' | grep -E "^${name}-(sw|client|n[0-9]+)$" || true
}

down() {
    local ns pids
    for ns in $(our_namespaces); do
        pids=$(ip netns pids "$ns" || true)
        if [ -n "$pids" ]; then
            # shellcheck disable=SC2086  # one pid per word
            kill -TERM $pids 2>/dev/null || true
        fi
    done
    for ns in $(our_namespaces); do
        for _ in 1 2 3 4 5 6 7 8 9 10; do
            [ -z "$(ip netns pids "$ns" || true)" ] && break
            sleep 0.2
        done
        pids=$(ip netns pids "$ns" || true)
        if [ -n "$pids" ]; then
            # shellcheck disable=SC2086
            kill -KILL $pids 2>/dev/null || true
        fi
        ip netns delete "$ns"
    done
    rm -rf "$state"
}

# shape DEV NS RATE DELAY: tbf at RATE on DEV's egress, netem DELAY before it unless "".
shape() {
    local dev=$1 ns=$2 rate=$3 delay=$4 burst
    burst=$(burst_bytes "$rate")
    if [ -n "$delay" ]; then
        if ! tc -n "$ns" qdisc add dev "$dev" root handle 1: netem delay "$delay" limit 100000; then
            echo "$0: cannot add the netem qdisc for --delay (no sch_netem in this kernel?)" >&2
            return 1
        fi
        tc -n "$ns" qdisc add dev "$dev" parent 1:1 handle 10: \
            tbf rate "$rate" burst "$burst" latency 200ms
    else
        tc -n "$ns" qdisc add dev "$dev" root handle 1: tbf rate "$rate" burst "$burst" latency 200ms
    fi
}

# The token bucket: 1 ms at the rate, at least 64 KiB (one GSO packet).
burst_bytes() {
    local rate=$1 num unit bps
    if [[ ! $rate =~ ^([0-9]+)(kbit|mbit|gbit)$ ]]; then
        echo "$0: --rate must be a number with kbit, mbit or gbit, got '$rate'" >&2
        exit 2
    fi
    num=${BASH_REMATCH[1]}
    unit=${BASH_REMATCH[2]}
    case $unit in
        kbit) bps=$((num * 1000)) ;;
        mbit) bps=$((num * 1000000)) ;;
        gbit) bps=$((num * 1000000000)) ;;
    esac
    local b=$((bps / 8 / 1000))
    echo $((b > 65536 ? b : 65536))
}

up() {
    local count=$1 rate=$2 delay=$3 slots=$4 hostfile=$5 i ns addr
    down
    mkdir -p "$state"
    trap 'echo "$0: up failed; removing what it made" >&2; down' ERR
    ip netns add "$name-sw"
    ip -n "$name-sw" link set lo up
    ip -n "$name-sw" link add "$bridge" type bridge
    ip -n "$name-sw" link set "$bridge" up
    : >"$state/hosts"
    for ((i = 0; i <= count; i++)); do
        if [ "$i" -eq "$count" ]; then
            ns=$name-client
            addr=$subnet.250
        else
            ns=$name-n$i
            addr=$subnet.$((11 + i))
        fi
        ip netns add "$ns"
        ip -n "$ns" link set lo up
        # Both ends are made inside their namespaces: never in the root one.
        ip -n "$name-sw" link add "nprc-p$i" type veth peer name "$node_if" netns "$ns"
        ip -n "$name-sw" link set "nprc-p$i" master "$bridge"
        ip -n "$name-sw" link set "nprc-p$i" up
        ip -n "$ns" addr add "$addr/24" dev "$node_if"
        ip -n "$ns" link set "$node_if" up
        shape "$node_if" "$ns" "$rate" "$delay"
        ip -n "$name-sw" link set "nprc-p$i" txqueuelen 10000
        shape "nprc-p$i" "$name-sw" "$rate" ""
        echo "$addr $ns" >>"$state/hosts"
    done
    : >"$hostfile"
    for ((i = 0; i < count; i++)); do
        echo "$subnet.$((11 + i)):$slots" >>"$hostfile"
    done
    printf '%s\n' "rate=$rate" "delay=$delay" "nodes=$count" "hostfile=$hostfile" >"$state/info"
    trap - ERR
    echo "$name: $count nodes ($subnet.11-$subnet.$((10 + count))) and $name-client" \
        "($subnet.250), links $rate, delay ${delay:-0}; hostfile $hostfile"
}

# rate RATE: change every tbf of the cluster (both directions of every link).
reshape() {
    local rate=$1 burst ns i=0
    burst=$(burst_bytes "$rate")
    if [ ! -r "$state/hosts" ]; then
        echo "$0: no cluster '$name' is up (no $state/hosts)" >&2
        exit 1
    fi
    while read -r _ ns; do
        # With --delay the node's tbf hangs under netem (handle 10:).
        if tc -n "$ns" qdisc show dev "$node_if" | grep -q netem; then
            tc -n "$ns" qdisc change dev "$node_if" parent 1:1 handle 10: \
                tbf rate "$rate" burst "$burst" latency 200ms
        else
            tc -n "$ns" qdisc change dev "$node_if" root tbf rate "$rate" burst "$burst" latency 200ms
        fi
        tc -n "$name-sw" qdisc change dev "nprc-p$i" root tbf rate "$rate" burst "$burst" latency 200ms
        i=$((i + 1))
    done <"$state/hosts"
    sed -i "s/^rate=.*/rate=$rate/" "$state/info"
}

status() {
    local ns
    if [ -r "$state/info" ]; then cat "$state/info"; fi
    for ns in $(our_namespaces); do
        echo "== $ns"
        ip -n "$ns" -brief addr
        tc -n "$ns" qdisc show
    done
}

# ns HOST: the namespace whose node has address (or name) HOST.
namespace_of() {
    local host=$1 addr ns
    if [ ! -r "$state/hosts" ]; then
        echo "$0: no cluster '$name' is up (no $state/hosts)" >&2
        exit 1
    fi
    while read -r addr ns; do
        if [ "$host" = "$addr" ] || [ "$host" = "$ns" ]; then
            echo "$ns"
            return 0
        fi
    done <"$state/hosts"
    echo "$0: '$host' is no node of cluster '$name'" >&2
    exit 1
}

[ "$#" -ge 1 ] || usage
command=$1
shift
case $command in
    up)
        [ "$#" -ge 1 ] || usage
        count=$1
        shift
        if [[ ! $count =~ ^[0-9]+$ ]] || [ "$count" -lt 1 ] || [ "$count" -gt 200 ]; then
            echo "$0: N must be a node count in 1..200, got '$count'" >&2
            exit 2
        fi
        rate=100mbit
        delay=""
        slots=1
        hostfile=$state/hostfile
        while [ "$#" -gt 0 ]; do
            [ "$#" -ge 2 ] || usage
            case $1 in
                --rate) rate=$2 ;;
                --delay) delay=$2 ;;
                --slots) slots=$2 ;;
                --hostfile) hostfile=$2 ;;
                *) usage ;;
            esac
            shift 2
        done
        burst_bytes "$rate" >/dev/null
        if [ -n "$delay" ] && [[ ! $delay =~ ^[0-9.]+(us|ms)$ ]]; then
            echo "$0: --delay must be a number with us or ms, got '$delay'" >&2
            exit 2
        fi
        if [[ $delay =~ ^[0.]+(us|ms)$ ]]; then delay=""; fi
        if [[ ! $slots =~ ^[0-9]+$ ]] || [ "$slots" -lt 1 ]; then
            echo "$0: --slots must be a positive integer, got '$slots'" >&2
            exit 2
        fi
        up "$count" "$rate" "$delay" "$slots" "$hostfile"
        ;;
    down) down ;;
    rate)
        [ "$#" -eq 1 ] || usage
        reshape "$1"
        ;;
    status) status ;;
    ns)
        [ "$#" -eq 1 ] || usage
        namespace_of "$1"
        ;;
    exec)
        [ "$#" -ge 2 ] || usage
        ns=$(namespace_of "$1")
        shift
        # MPICH's default netmod (UCX) sees one kernel and would move data
        # between our "hosts" through shared memory, bypassing the links: use
        # libfabric's TCP provider on the node's link. mpiexec passes these on.
        exec ip netns exec "$ns" env MPIR_CVAR_CH4_NETMOD="${MPIR_CVAR_CH4_NETMOD:-ofi}" \
            FI_PROVIDER="${FI_PROVIDER:-tcp}" FI_TCP_IFACE="${FI_TCP_IFACE:-$node_if}" "$@"
        ;;
    *) usage ;;
esac
