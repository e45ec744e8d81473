#!/usr/bin/env bash
# The hardening of the built binaries (SECURITY.md), checked with readelf:
# PIE (ELF type DYN with an interpreter), full RELRO (GNU_RELRO + BIND_NOW),
# a non-executable stack, the stack protector, and, in optimised builds
# without sanitizers, FORTIFY's checked functions.
#   hardening_test.sh FORTIFY(yes|no) BINARY...
set -uo pipefail
fortify=$1; shift
fail=0
check() { # binary, description, command...
  local bin=$1 what=$2; shift 2
  if "$@" >/dev/null 2>&1; then echo "ok   $(basename "$bin"): $what"
  else echo "FAIL $(basename "$bin"): $what"; fail=1; fi
}
for bin in "$@"; do
  check "$bin" "PIE (type DYN)" bash -c "readelf -h '$bin' | grep -q 'Type:.*DYN'"
  check "$bin" "PIE (has an interpreter)" bash -c "readelf -l '$bin' | grep -q INTERP"
  check "$bin" "RELRO" bash -c "readelf -l '$bin' | grep -q GNU_RELRO"
  check "$bin" "BIND_NOW" bash -c "readelf -d '$bin' | grep -Eq 'BIND_NOW|FLAGS.*NOW'"
  check "$bin" "non-executable stack" bash -c "readelf -lW '$bin' | grep GNU_STACK | grep -qv RWE"
  check "$bin" "stack protector" bash -c "readelf -sW '$bin' | grep -q __stack_chk_fail"
  if [ "$fortify" = yes ]; then
    check "$bin" "FORTIFY_SOURCE" bash -c "readelf -sW '$bin' | grep -Eq '__[a-z]+_chk@'"
  fi
done
[ $fail -eq 0 ] && echo "hardening: all checks passed"
exit $fail
