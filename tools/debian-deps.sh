#!/usr/bin/env bash
# Install the named Debian packages when they are missing.
# Usage: tools/debian-deps.sh PACKAGE...
# A package counts as present when a command of its name is on PATH or dpkg
# lists it as installed (library packages such as libegl1).
set -euo pipefail
missing=()
for pkg in "$@"; do
    command -v "$pkg" >/dev/null 2>&1 && continue
    if command -v dpkg-query >/dev/null 2>&1 &&
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        continue
    fi
    missing+=("$pkg")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "debian-deps: missing ${missing[*]}; install them (apt-get install ${missing[*]})" >&2
    echo "debian-deps: tests that need them will be skipped" >&2
    exit 0
fi
echo "debian-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
