#!/usr/bin/env bash
# Installs Debian's redis-server (and openssl, for the TLS test's certificates) when missing;
# the Redis board tests start their own servers.
set -euo pipefail
if command -v redis-server >/dev/null 2>&1 && command -v openssl >/dev/null 2>&1; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
  echo "redis-server or openssl is missing and installing needs root: apt-get install -y redis-server openssl" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq redis-server openssl >/dev/null
# The package starts a system server on 6379; the tests do not need it.
(service redis-server stop || systemctl stop redis-server) >/dev/null 2>&1 || true
command -v redis-server >/dev/null && command -v openssl >/dev/null
