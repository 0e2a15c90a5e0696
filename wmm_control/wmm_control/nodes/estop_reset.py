"""``ros2 run wmm_control estop_reset [NODE ...]``: clear the e-stop latch and any latched fault of the
WMM controllers (doc/ARCHITECTURE.md, "Safety contract"); motion then resumes from rest (ramp).

Each controller serves its own ``~/estop_reset`` (std_srvs/srv/Trigger); it refuses (success false,
the reason in the message) while the e-stop is still pressed or, with ``require_estop_heartbeat``, the
heartbeat is silent. This tool waits for every
named node's service (default: both controllers), calls each (re-sending the idempotent request
every 2 s until an answer comes, as a just-discovered reply path can drop one) and prints one line per node, so one
command resets the whole robot and says which node did or did not answer. Relative node names follow
this tool's namespace: ``--namespace robot1`` (or ``--ros-args -r __ns:=/robot1``) resets the robot
started with ``namespace:=robot1``.

Exit status: 0 every node answered with success; 1 a node did not answer within ``--timeout`` or
refused; 2 bad usage. Interrupted (SIGINT/SIGTERM) it prints the answers it had, then one line
``estop_reset: interrupted; not reset: NODE ...`` and exits 0 after its clean shutdown, like every
WMM executable (issue 16: ``ros2 launch`` reports it as finished cleanly); the line says what was
not done.
"""
from __future__ import annotations

import argparse
import sys
from typing import List, Optional, Sequence

from wmm_control import topics
from wmm_control.exit_deadline import teardown_deadline
from wmm_control.service_call import call_resending

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
EXIT_INTERRUPTED = 0     # a requested, clean shutdown (issue 16); the printed line says what was not done


def service_name(node: str) -> str:
    """The reset service of ``node``: absolute if ``node`` is, else relative (resolved in our namespace)."""
    return node.rstrip('/') + topics.ESTOP_RESET[1:]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='estop_reset', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('nodes', nargs='*', default=list(topics.ESTOP_RESET_NODES), metavar='NODE',
                   help='controllers to reset (default: %(default)s)')
    p.add_argument('--timeout', type=float, default=10.0, metavar='S',
                   help='seconds to wait for each service and its answer (default 10)')
    p.add_argument('--namespace', default=None, metavar='NAME',
                   help="the robot's namespace (default: this tool's, i.e. the root or --ros-args -r __ns:=)")
    return p


def reset(node, names: Sequence[str], timeout: float, executor, results: Optional[list] = None) -> List[tuple]:
    """Call every node's reset service; ``[(node, ok, message)]`` in the order given (appended to
    ``results`` as they come, so an interrupt keeps the answers already had)."""
    from std_srvs.srv import Trigger
    results = [] if results is None else results
    clients = [(n, node.create_client(Trigger, service_name(n))) for n in names]
    for n, client in clients:
        if not client.wait_for_service(timeout_sec=timeout):
            results.append((n, False, f'no service {node.resolve_service_name(service_name(n))} within '
                                      f'{timeout:g} s (is the node running?)'))
            continue
        res, sent = call_resending(client, Trigger.Request(), timeout,
                                   lambda dt: executor.spin_once(timeout_sec=dt))
        if res is None:
            results.append((n, False, f'no answer within {timeout:g} s ({sent} requests sent)'))
        else:
            results.append((n, bool(res.success), res.message))
    for _, client in clients:
        node.destroy_client(client)
    return results


def _print_results(results) -> None:
    for n, ok, message in results:
        print(f'{n}: {"ok" if ok else "FAILED"}: {message}', flush=True)


def _interrupted(results, names) -> int:
    _print_results(results)
    done = {n for n, ok, _ in results if ok}
    left = [n for n in names if n not in done]
    print('estop_reset: interrupted; ' + (f'not reset: {" ".join(left)}' if left else 'every node was reset'),
          flush=True)
    return EXIT_INTERRUPTED


def main(argv: Optional[Sequence[str]] = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.utilities import remove_ros_args
    argv = list(sys.argv if argv is None else argv)
    opts = build_parser().parse_args(remove_ros_args(argv)[1:])
    if not opts.timeout > 0:
        print('estop_reset: error: --timeout must be > 0', file=sys.stderr)
        return EXIT_USAGE
    ns = None
    if opts.namespace is not None:
        try:
            ns = topics.normalize_namespace(opts.namespace) or '/'
        except ValueError as exc:
            print(f'estop_reset: error: --namespace: {exc}', file=sys.stderr)
            return EXIT_USAGE
    node = None
    results: list = []
    code = EXIT_FAILED          # what an exception on the way out leaves (it is raised all the same)
    try:
        rclpy.init(args=argv)
        node = rclpy.create_node('estop_reset', **({'namespace': ns} if ns else {}))
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        reset(node, opts.nodes, opts.timeout, executor, results)
        _print_results(results)
        code = EXIT_OK if all(ok for _, ok, _ in results) else EXIT_FAILED
    except KeyboardInterrupt:
        code = _interrupted(results, opts.nodes)
    except (ExternalShutdownException, RuntimeError):
        # SIGTERM: rclpy's handler shuts the context down under the waiting call (an RCLError)
        if rclpy.ok():
            raise
        code = _interrupted(results, opts.nodes)
    finally:
        # the answers are printed: a DDS teardown that livelocks (CI, twice) must not keep us
        teardown_deadline(code)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
