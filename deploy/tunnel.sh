#!/usr/bin/env bash
# Forward the service (and optionally the web gateway) from a cluster node to
# this machine over ssh, so nothing but ssh has to be reachable.
#
#   deploy/tunnel.sh [user@]GATEWAY NODE [SERVICE_PORT] [WEB_PORT]
#
# Then: npr-cluster client orbit --connect tcp://127.0.0.1:SERVICE_PORT
#  or   open http://127.0.0.1:WEB_PORT/?token=... (the token the gateway printed)
set -euo pipefail

if [ "$#" -lt 2 ]; then
    echo "usage: $0 [user@]GATEWAY NODE [SERVICE_PORT] [WEB_PORT]" >&2
    exit 2
fi
gateway=$1
node=$2
service_port=${3:-5555}
web_port=${4:-}

forwards=(-L "$service_port:$node:$service_port")
if [ -n "$web_port" ]; then
    forwards+=(-L "$web_port:$node:$web_port")
fi
echo "forwarding 127.0.0.1:$service_port to $node:$service_port via $gateway" >&2
exec ssh -N -o ExitOnForwardFailure=yes "${forwards[@]}" "$gateway"
