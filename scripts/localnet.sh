#!/usr/bin/env bash
# Run a command in a private network namespace whose only interface is loopback, so no DDS byte can
# leave this machine whatever a library does. Why: in LOCALHOST discovery mode rmw_fastrtps (8.4.x)
# appends its own unrestricted UDPv4 transport to the one of our Fast DDS profile, and that transport
# binds (idle) sender sockets to every interface. Inside this namespace there is only 127.0.0.1.
# Falls back to running the command directly (profile + LOCALHOST only) where namespaces are not
# allowed, and says so. WMM_LOCALNET=0 disables it.
set -euo pipefail
if [ "${WMM_LOCALNET:-1}" = 0 ] || [ "${WMM_IN_LOCALNET:-}" = 1 ]; then exec "$@"; fi
inner='ip link set lo up 2>/dev/null || python3 - <<"PY"
import fcntl, socket, struct
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
ifr = struct.pack("16sH14s", b"lo", 0, b"")
flags = struct.unpack("16sH14s", fcntl.ioctl(s, 0x8913, ifr))[1]
fcntl.ioctl(s, 0x8914, struct.pack("16sH14s", b"lo", flags | 1, b""))
PY
exec "$@"'
export WMM_IN_LOCALNET=1
if unshare --net -- true 2>/dev/null; then
  exec unshare --net -- bash -c "$inner" bash "$@"
elif unshare --map-root-user --net -- true 2>/dev/null; then
  exec unshare --map-root-user --net -- bash -c "$inner" bash "$@"
fi
echo "localnet: network namespaces are not available here; running with the loopback-only Fast DDS profile and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST alone" >&2
export WMM_IN_LOCALNET=0
exec "$@"
