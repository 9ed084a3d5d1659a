"""The console-script main loop of the nodes: spin until SIGINT, SIGTERM or shutdown.

SIGINT and SIGTERM only set a flag that the spin loop checks between callbacks, and rclpy
installs no signal handler of its own. With rclpy's handlers (the default of ``rclpy.init``) a
signal shuts the context down at once and raises KeyboardInterrupt wherever Python happens to
be: inside rclpy converting a message (Python called from C++) it surfaces as a RuntimeError,
and a wait set or publisher of the context just shut down raises an RCLError, so that under
load a Ctrl-C could end a node with a traceback and exit status 1 instead of 0.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable

from ..config import ParameterError

__all__ = ["run_node", "WAKE_SECONDS"]

#: Longest wait of the spin loop, s: how late a signal may be noticed when no callback is due
#: (a steer_node without messages, a paused sim_node). Timers and messages end a wait earlier;
#: a busy node pays only for the timeout timer that each wait creates (microseconds).
WAKE_SECONDS = 0.1


def run_node(name: str, make: Callable[[], object], args=None) -> int:
    """Run the node that ``make()`` builds until SIGINT, SIGTERM or shutdown.

    Parameters
    ----------
    name : the console script's name, at the start of an error message.
    make : builds the node: an object with ``node`` (the rclpy Node) and ``destroy()``. It may
        raise :class:`~swimmer_sim.config.ParameterError` for a bad start-up parameter. An
        optional attribute ``exit_status`` (None while the node works) ends the loop when a
        callback sets it to an int, which becomes the exit status (the recorder sets 1 when
        its bag cannot be written). An optional method ``finish(executor)`` runs after a
        signal, before ``destroy()`` (the recorder takes what is still queued for it);
        ``destroy()`` is called after the loop in every case.
    args : command-line arguments for ``rclpy.init`` (None: ``sys.argv``).

    Returns
    -------
    int
        The exit status: 0 after a signal or a shutdown, 2 after a bad start-up parameter (the
        message, naming the parameter, is printed on stderr), else the node's ``exit_status``.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop: list[int] = []
    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        previous[signum] = signal.signal(signum, lambda number, frame: stop.append(number))
    built = None
    status = 0
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        built = make()
        executor = SingleThreadedExecutor()
        executor.add_node(built.node)
        while not stop and rclpy.ok() and getattr(built, "exit_status", None) is None:
            executor.spin_once(timeout_sec=WAKE_SECONDS)
        finish = getattr(built, "finish", None)
        if finish is not None and rclpy.ok() and getattr(built, "exit_status", None) is None:
            finish(executor)
    except ParameterError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        status = 2
    except ExternalShutdownException:       # the context was shut down by its owner
        pass
    finally:
        if built is not None:
            built.destroy()
            # set by a callback, or by destroy() itself (the recorder's last write failed)
            status = status or getattr(built, "exit_status", None) or 0
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return status
