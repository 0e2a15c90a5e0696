"""Console-script guard: a missing third-party module is one line naming it and its install command.

Every installed executable of the WMM packages runs its ``main()`` through :func:`entry` (see each
package's ``entry_points.py``). When an import fails because a dependency is not installed -- at
start or later, for a lazily imported one -- the executable prints ONE line (the missing package
and the command that installs it) to stderr and exits 1, instead of a traceback::

    wmm_sim player: the Python package 'mcap' is not installed; install it with:
        pip install --user --break-system-packages -r requirements/robot-pc.txt (in the WMM source tree)

(the same line, without the line break). Dependencies with a rosdep key are declared in the
packages' package.xml (``rosdep install`` installs them); mcap and mcap-ros2-support have no rosdep
key on Ubuntu 24.04 and come from ``requirements/robot-pc.txt``. Stdlib only: this must import when
everything else is missing.
"""
from __future__ import annotations

import importlib
import os
import sys
from typing import Callable, Dict, Optional, Sequence, Tuple

#: the one command that installs the pip-only dependencies on the robot PC (README, "On the robot PC")
PIP_COMMAND = 'pip install --user --break-system-packages -r requirements/robot-pc.txt (in the WMM source tree)'
#: the command that installs everything package.xml declares
ROSDEP_COMMAND = 'rosdep install --from-paths ros2_ws/src --ignore-src -y (in the WMM source tree)'
ROS_COMMAND = 'source /opt/ros/jazzy/setup.bash && source ros2_ws/install/setup.bash'

#: import name -> (what to install, how)
KNOWN: Dict[str, Tuple[str, str]] = {
    'mcap': ("the Python package 'mcap'", PIP_COMMAND),
    'mcap_ros2': ("the Python package 'mcap-ros2-support'", PIP_COMMAND),
    'foxglove': ("the Python package 'foxglove-sdk'", PIP_COMMAND),
    'serial': ("the Python package 'pyserial' (rosdep key python3-serial)", ROSDEP_COMMAND),
    'numpy': ("the Python package 'numpy' (rosdep key python3-numpy)", ROSDEP_COMMAND),
    'yaml': ("the Python package 'PyYAML' (rosdep key python3-yaml)", ROSDEP_COMMAND),
    'matplotlib': ("the Python package 'matplotlib' (rosdep key python3-matplotlib)", ROSDEP_COMMAND),
    'rclpy': ("the ROS 2 Python client 'rclpy' (is ROS 2 Jazzy sourced?)", ROS_COMMAND),
}
OWN = ('wmm_control', 'wmm_drivers', 'wmm_sim', 'wmm_msgs')


def missing_line(name: str) -> str:
    """The sentence for the missing top-level module ``name``."""
    top = (name or '?').split('.')[0]
    if top in KNOWN:
        what, how = KNOWN[top]
        return f'{what} is not installed; install it with: {how}'
    if top in OWN:
        return (f"the WMM package '{top}' is not built or not sourced; build and source the workspace: "
                f'{ROS_COMMAND}')
    return (f"the module '{top}' is not installed (a ROS package or a system dependency); install "
            f'what package.xml declares with: {ROSDEP_COMMAND}')


def run_guarded(target: str, needs: Sequence[str] = (), label: Optional[str] = None) -> int:
    """Import ``needs`` (what the executable imports late, e.g. pyserial at configure), then
    ``module:function``, and call it; a missing module -> one line on stderr, exit 1."""
    module, _, func = target.partition(':')
    label = label or os.path.basename(sys.argv[0] if sys.argv else module)
    import signal
    from wmm_control.exit_deadline import own_process
    own_process()                  # its DDS teardown may be bounded (exit_deadline)
    # SIGINT and SIGTERM raise KeyboardInterrupt until main() installs its own handling (the nodes:
    # wmm_control.nodes.common.init_ros); one before main() is up (the imports take seconds: rclpy,
    # numpy) or that main() lets through ends the process quietly, with nothing of its work begun or left
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _interrupt)
    try:
        for name in needs:
            importlib.import_module(name)
        return getattr(importlib.import_module(module), func or 'main')()
    except KeyboardInterrupt:
        return 0
    except ModuleNotFoundError as exc:
        package = module.split('.')[0]
        print(f'{package} {label}: {missing_line(exc.name or "")}', file=sys.stderr, flush=True)
        raise SystemExit(1)
    finally:
        # main() is over: the interpreter's finalisation resets a Python handler to the default, and a
        # second signal then (Ctrl-C, and the launch forwarding it) would kill it: "exit code -2"
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_IGN)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def entry(target: str, needs: Sequence[str] = ()) -> Callable[[], int]:
    """A console-script function that runs ``target`` (``'pkg.module:main'``) under :func:`run_guarded`,
    first importing ``needs``: the modules it imports only later (so they are missing at start, not
    after an hour)."""
    def main():
        return run_guarded(target, needs)
    main.__doc__ = f'{target} (missing dependencies reported in one line, exit 1)'
    main.target, main.needs = target, tuple(needs)
    return main
