"""First graph tests: processes exchange a wmm_msgs message; topics show up with their types; DDS stays local."""
import ipaddress
import os
import sys
import textwrap
from pathlib import Path

import pytest

from wmm_control import topics

pytestmark = pytest.mark.graph

TALKER = textwrap.dedent('''
    import rclpy
    from wmm_msgs.msg import TrackingError
    rclpy.init()
    node = rclpy.create_node('harness_talker')
    pub = node.create_publisher(TrackingError, '/wmm/tracking_error', 10)
    n = [0]
    def tick():
        n[0] += 1
        msg = TrackingError(e1=0.004, e2=0.006, e3=-0.2618, valid=True)
        msg.header.stamp.sec = n[0]
        pub.publish(msg)
    node.create_timer(0.02, tick)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
''')

ECHO = textwrap.dedent('''
    import rclpy
    from wmm_msgs.msg import TrackingError
    rclpy.init()
    node = rclpy.create_node('harness_echo')
    pub = node.create_publisher(TrackingError, '/wmm/test/echo', 10)
    def relay(msg):
        msg.e1 *= 2.0
        pub.publish(msg)
    node.create_subscription(TrackingError, '/wmm/tracking_error', relay, 10)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
''')


def _start_pair(ros_graph):
    ros_graph.start_command([sys.executable, '-c', TALKER], 'talker')
    ros_graph.start_command([sys.executable, '-c', ECHO], 'echo')


def test_two_processes_exchange_a_wmm_message(ros_graph, ros_node):
    from wmm_msgs.msg import TrackingError
    got = ros_node.collect('/wmm/test/echo', TrackingError)
    _start_pair(ros_graph)
    ros_node.wait_for_publishers('/wmm/test/echo', 1, graph=ros_graph)
    ros_node.wait_for_messages('/wmm/test/echo', 3, timeout=30, graph=ros_graph)
    ros_graph.assert_alive()
    msg = got[-1]
    assert msg.e1 == pytest.approx(0.008)   # doubled by the echo process: it really went through it
    assert msg.e2 == pytest.approx(0.006) and msg.valid


def test_topics_appear_with_their_contract_types(ros_graph, ros_node):
    _start_pair(ros_graph)
    ros_node.wait_for_topics({topics.TRACKING_ERROR: topics.TOPIC_BY_NAME[topics.TRACKING_ERROR].type,
                              '/wmm/test/echo': 'wmm_msgs/msg/TrackingError'}, graph=ros_graph)
    ros_node.wait_for_nodes(['harness_talker', 'harness_echo'], graph=ros_graph)


def test_harness_tears_processes_down(ros_graph):
    proc = ros_graph.start_command([sys.executable, '-c', 'import time; time.sleep(600)'], 'sleeper')
    assert proc.alive()
    ros_graph.stop_all(timeout=2)
    assert not proc.alive()


# --- DDS stays on this machine --------------------------------------------------------------------

def _socket_inodes(pid):
    inodes = set()
    fd_dir = Path(f'/proc/{pid}/fd')
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[8:-1])
    return inodes


def _parse_addr(hexaddr, v6):
    addr, port = hexaddr.split(':')
    raw = bytes.fromhex(addr)
    if v6:  # four little-endian 32-bit words
        raw = b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
        return ipaddress.IPv6Address(raw), int(port, 16)
    return ipaddress.IPv4Address(raw[::-1]), int(port, 16)


def _inet_sockets(pid):
    """(proto, local_ip, local_port, remote_ip) of every inet socket the process holds."""
    inodes = _socket_inodes(pid)
    found = []
    for proto in ('udp', 'tcp', 'udp6', 'tcp6'):
        table = Path(f'/proc/{pid}/net/{proto}')
        if not table.exists():
            continue
        for line in table.read_text().splitlines()[1:]:
            cols = line.split()
            if cols[9] in inodes:
                local, lport = _parse_addr(cols[1], proto.endswith('6'))
                remote, _ = _parse_addr(cols[2], proto.endswith('6'))
                found.append((proto, local, lport, remote))
    return found


def _allowed(ip):
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped:
        ip = ip.ipv4_mapped
    return ip.is_loopback or ip.is_unspecified or ip.is_multicast


def _only_loopback_interface():
    names = [line.split(':')[0].strip() for line in Path('/proc/net/dev').read_text().splitlines()[2:]]
    return names == ['lo']


def _rtps_ports(domain_id):
    """Every port RTPS derives for this domain (multicast + unicast, participants 0..119)."""
    base = 7400 + 250 * domain_id
    return {base, base + 1} | {base + 10 + 2 * i for i in range(120)} | {base + 11 + 2 * i for i in range(120)}


def test_no_socket_leaves_loopback(ros_graph, ros_node, dds_domain_id):
    """While a graph runs, no socket of its processes is bound to (or connected to) a non-local address.

    Inside the private namespace of scripts/localnet.sh (make test, make sim, CI) the check is strict
    for every inet socket. Outside it, rmw_fastrtps's own LOCALHOST transport binds idle sender sockets
    to every interface (see localnet.sh), so there the check covers every socket that receives RTPS
    traffic (the domain's discovery and data ports) -- what peers could ever address.
    """
    from wmm_msgs.msg import TrackingError
    ros_node.collect('/wmm/test/echo', TrackingError)
    _start_pair(ros_graph)
    ros_node.wait_for_messages('/wmm/test/echo', 3, timeout=30, graph=ros_graph)
    strict = _only_loopback_interface()
    ports = _rtps_ports(dds_domain_id)
    checked = 0
    for pid in [p.pid for p in ros_graph.processes] + [os.getpid()]:
        for proto, local, lport, remote in _inet_sockets(pid):
            if not strict and lport not in ports:
                continue
            checked += 1
            assert _allowed(local), f'pid {pid}: {proto} socket bound to {local}:{lport}'
            assert _allowed(remote), f'pid {pid}: {proto} socket connected to {remote}'
    assert checked > 0, 'no inet sockets found: the check inspected nothing'
