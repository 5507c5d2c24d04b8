#!/bin/bash
# Two "hosts" on this one machine, for running mpirun across a real (virtual) wire:
# network namespaces msA and msB joined by a veth pair, so TCP between ranks crosses
# msa0 <-> msb0 instead of loopback.  Each namespace has its own lo, so 127.0.0.1 in one
# is not the other's.  bench/netns_rsh is the matching ssh stand-in for mpirun.
#
#   bash bench/netns_hosts.sh up     # msA: msa0 10.77.0.1/24 (hostA), msB: msb0 10.77.0.2/24 (hostB)
#   bash bench/netns_hosts.sh down   # deletes both namespaces (and with them the veth pair)
#
# Hostnames are not set here: a hostname belongs to a UTS namespace, not to a network
# namespace, so whatever runs "on" a host is started as
#   ip netns exec msA unshare --uts sh -c 'hostname hostA; exec ...'
# (bench/netns_rsh does this for hostB), which never touches the real host's name.
# Needs root (ip netns).  Touches nothing outside the two namespaces, except that `down`
# removes the OpenMPI session dirs /tmp/ompi.hostA.*, /tmp/ompi.hostB.* a killed run leaves.
set -euo pipefail

A=msA B=msB IFA=msa0 IFB=msb0 IPA=10.77.0.1 IPB=10.77.0.2 PFX=24

# one ICMP echo, at most 2 s; iputils-ping is not installed on every machine (it is not
# here), so fall back to a raw socket in python3 (we are root anyway)
ping1() {  # NETNS DEST
  if command -v ping >/dev/null; then timeout 5 ip netns exec "$1" ping -c1 -W2 -q "$2" >/dev/null; return; fi
  timeout 5 ip netns exec "$1" /usr/bin/python3 - "$2" <<'PY'
import os, socket, struct, sys
dst = sys.argv[1]; ident = os.getpid() & 0xffff
def csum(b):
    s = sum(struct.unpack('!%dH' % (len(b) // 2), b)); s = (s >> 16) + (s & 0xffff); s += s >> 16
    return ~s & 0xffff
body = struct.pack('!BBHHH', 8, 0, 0, ident, 1) + b'netns-up'
s = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_ICMP); s.settimeout(2)
s.sendto(struct.pack('!BBHHH', 8, 0, csum(body), ident, 1) + b'netns-up', (dst, 0))
while True:
    try: d, (src, _) = s.recvfrom(1500)
    except socket.timeout: sys.exit(1)
    h = (d[0] & 15) * 4
    if src == dst and d[h] == 0 and struct.unpack('!H', d[h + 4:h + 6])[0] == ident: break
PY
}

up() {
  # ip (iproute2) and unshare (util-linux) come with most Debian systems, not with every minimal one
  command -v ip >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq iproute2; }
  for ns in $A $B; do [ -e /run/netns/$ns ] || ip netns add $ns; done
  # the veth pair is made with its ends already inside the namespaces, so it never
  # appears in the real host's namespace
  if ! ip -n $A link show $IFA >/dev/null 2>&1; then
    ip -n $B link del $IFB 2>/dev/null || true   # a half left over from an earlier try
    ip link add $IFA netns $A type veth peer name $IFB netns $B
  fi
  ip -n $A addr replace $IPA/$PFX dev $IFA
  ip -n $B addr replace $IPB/$PFX dev $IFB
  for ns in $A $B; do ip -n $ns link set lo up; done
  ip -n $A link set $IFA up
  ip -n $B link set $IFB up
  # a fresh veth can take a moment to get carrier: up to 3 tries of 2 s each way
  for try in 1 2 3; do ping1 $A $IPB && ping1 $B $IPA && break
    [ $try = 3 ] && { echo "netns_hosts: $IPA <-> $IPB: no ICMP echo reply" >&2; exit 1; }
  done
  echo "netns up: $A/$IFA $IPA (hostA) <-> $B/$IFB $IPB (hostB)"
}

ns_pids() {  # the processes still inside either namespace
  local ns
  for ns in $A $B; do
    if [ -e /run/netns/$ns ]; then ip netns pids $ns; fi
  done | tr '\n' ' '
}

down() {
  # a namespace lives on (veth included) while a process is inside it, so first end what
  # still runs on the two hosts (a stuck mpirun/orted): TERM, then KILL after 2 s
  local pids ns
  pids=$(ns_pids)
  if [ -n "${pids// /}" ]; then
    echo "netns_hosts: ending processes on the hosts: $pids" >&2
    kill $pids 2>/dev/null || true
    for _ in 1 2 3 4; do pids=$(ns_pids); [ -z "${pids// /}" ] && break; sleep 0.5; done
    if [ -n "${pids// /}" ]; then kill -9 $pids 2>/dev/null || true; fi
  fi
  # deleting a namespace deletes the veth end in it, and with it the peer
  for ns in $A $B; do
    if [ -e /run/netns/$ns ]; then ip netns del $ns; fi
  done
  # OpenMPI session dirs that a killed mpirun/orted left (/tmp/ompi.<hostname>.<uid>);
  # the names hostA/hostB exist only on these two hosts
  rm -rf /tmp/ompi.hostA.* /tmp/ompi.hostB.*
  echo "netns down"
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  *) echo "usage: $0 up|down" >&2; exit 2 ;;
esac
