#!/usr/bin/env bash
# Install the named Debian packages when their command is missing.
# Usage: tools/debian-deps.sh PACKAGE... (the package name is the command name)
set -euo pipefail
missing=()
for pkg in "$@"; do
    command -v "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ]; then
    echo "debian-deps: missing ${missing[*]}; install them (apt-get install ${missing[*]}) or run as root" >&2
    echo "debian-deps: tests that need them will be skipped" >&2
    exit 0
fi
echo "debian-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
