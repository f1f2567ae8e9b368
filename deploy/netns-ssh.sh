#!/usr/bin/env bash
# An ssh stand-in for Hydra's launcher on a namespace cluster
# (deploy/netns-cluster.sh): runs the command in the node's network namespace
# instead of on another machine.
#
#   mpiexec -launcher ssh -launcher-exec deploy/netns-ssh.sh -f HOSTFILE ...
#
# Takes ssh's arguments: options (ignored), the host, then the command, which
# like ssh it hands to a shell as one string. Needs root. NPRC_NAME as for
# netns-cluster.sh.
set -euo pipefail

while [ "$#" -gt 0 ] && [[ $1 == -* ]]; do
    case $1 in
        -[bcDEeFIiJLlmOopQRSWw]) shift 2 ;; # ssh options that take a value
        *) shift ;;
    esac
done
if [ "$#" -lt 2 ]; then
    echo "usage: $0 [ssh options] HOST COMMAND..." >&2
    exit 2
fi
host=$1
shift
ns=$("$(dirname "$0")/netns-cluster.sh" ns "$host")
exec ip netns exec "$ns" sh -c "$*"
