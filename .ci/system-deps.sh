#!/usr/bin/env bash
# System libraries of the cross-tool tests (tests/test_interop.py), called by .ci/run.
# ecos (pip package ecospy, installed with the "test" extra) links Intel oneTBB: Debian's libtbb12.
# libcosimpy and fmpy.ssp need nothing beyond their wheels.
set -euo pipefail
if /sbin/ldconfig -p 2>/dev/null | grep -q 'libtbb\.so\.12'; then
    exit 0
fi
if ! command -v apt-get >/dev/null; then
    echo "system-deps: no apt-get here; install libtbb12 (oneTBB) for ecospy, or its tests fail" >&2
    exit 0
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
$sudo apt-get update -qq
$sudo apt-get install -y -qq libtbb12
