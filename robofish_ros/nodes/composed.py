"""Every node of the graph in one process, on one executor (``run_stack.py --composed``).

    python -m robofish_ros.nodes.composed --params-file PARAMS \\
        --node recorder=recorder@/ --node cpg=cpg@/ ... --node episode_manager=episode_manager@/

Each ``--node KEY=NODE@NAMESPACE`` is built as its own process would build it: the node's class
with ``--ros-args -r __ns:=NAMESPACE --params-file PARAMS`` as its own arguments (rclpy's
``cli_args``), so names, topics, parameters and QoS are those of separate processes. The nodes
share one rclpy context and one executor (rclpy's EventsExecutor unless ``ROBOFISH_EXECUTOR`` says
``single``), and so save what a process costs a period: its own wait set and wake-ups, its own
DDS participant. Messages between them still go through DDS (rclpy has no intra-process
transport), so the bag and every outside reader see the same traffic.

The loop is ``common.run``'s for many nodes: each node's ``poll`` between callbacks, the shortest
wait asked for. The run ends as the separate processes' does: the manager finishes, the stepping
nodes follow its ``done`` event, the recorder takes what is still in flight and closes the bag
last. A node that fails (a callback raises, or the node ends with an exit code) stops the run; the
last line names it as ``composed: node KEY ...``, which the supervisor reads (apps/stack.py).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import operator
import os
import signal
import sys
import time
import traceback
from collections import Counter

import rclpy
from rclpy.time import Time

from . import COMPOSED_FAILURE_PREFIX as FAILURE_PREFIX
from . import ACK_WAIT_S, LISTENER_NODES
from . import common

# the class of each node module (the module's main() runs the same class in a process of its own)
NODE_CLASSES = {
    "recorder": "Recorder",
    "fish_dynamics": "FishDynamics",
    "cpg": "CPGNode",
    "current_source": "CurrentSource",
    "range_sensor": "RangeSensorNode",
    "policy": "PolicyNode",
    "plant_interface": "PlantInterface",
    "episode_manager": "EpisodeManager",
    "foxglove_bridge": "FoxgloveBridge",
}
# nodes that run until they are asked to stop (they end with the run, never end it)
LISTENERS = LISTENER_NODES


def node_class(node: str):
    module = importlib.import_module(f"robofish_ros.nodes.{node}")
    return getattr(module, NODE_CLASSES[node])


def _spec(text: str) -> tuple[str, str, str]:
    key, sep, rest = text.partition("=")
    node, sep2, namespace = rest.partition("@")
    if not (sep and sep2 and key and node in NODE_CLASSES and namespace.startswith("/")):
        raise argparse.ArgumentTypeError(f"--node {text!r}: want KEY=NODE@/NAMESPACE with NODE one of "
                                         f"{', '.join(NODE_CLASSES)}")
    return key, node, namespace


def _culprit(exc: BaseException, nodes: dict) -> str:
    """The key of the node whose method raised ``exc`` (the innermost frame whose ``self`` is one)."""
    by_id = {id(n): k for k, n in nodes.items()}
    key = "?"
    tb = exc.__traceback__
    while tb is not None:
        owner = by_id.get(id(tb.tb_frame.f_locals.get("self")))
        if owner is not None:
            key = owner
        tb = tb.tb_next
    return key


class Profile:
    """Where the composed process's time goes (``--profile FILE``): wall seconds in rclpy's publish (by
    topic), in each node's subscription callbacks less the publishing they do (by node; rclpy's own
    /clock callbacks apart), in the nodes' polls, and in the executor outside the callbacks (waiting,
    taking and deserialising, dispatching). Installed before the nodes are built: it wraps
    ``Publisher.publish`` and every callback given to ``Node.create_subscription``, keeping each
    callback's arity (rclpy passes a MessageInfo only to a callback that cannot take the message alone)."""

    def __init__(self):
        self.publish_s: Counter = Counter()
        self.publish_n: Counter = Counter()
        self.callback_s: Counter = Counter()
        self.callback_n: Counter = Counter()
        self.poll_s = 0.0
        self.spin_s = 0.0
        self.spins = 0
        self.active = False  # counting: only while episodes run (the manager's run phase), not start-up or the end
        self._published = 0.0  # publish seconds so far, to take out of the callback that published

    def install(self) -> None:
        from rclpy.node import Node
        from rclpy.publisher import Publisher

        prof, clock = self, time.perf_counter
        publish, create = Publisher.publish, Node.create_subscription

        def timed_publish(pub, msg):
            if not prof.active:
                return publish(pub, msg)
            t0 = clock()
            try:
                publish(pub, msg)
            finally:
                dt = clock() - t0
                prof._published += dt
                prof.publish_s[pub.topic_name] += dt
                prof.publish_n[pub.topic_name] += 1

        def timed_create(node, msg_type, topic, callback, *args, **kwargs):
            owner = getattr(getattr(callback, "func", callback), "__module__", None) or ""  # a partial's function
            # rclpy's own /clock callbacks (use_sim_time), and SharedClock's in their stead
            of_clock = owner.startswith("rclpy") or getattr(callback, "__qualname__", "") == "SharedClock.on_clock"
            key = "rclpy (its own callbacks: /clock for use_sim_time)" if of_clock else node.get_name()

            def run(*a):
                if not prof.active:
                    return callback(*a)
                t0, p0 = clock(), prof._published
                try:
                    callback(*a)
                finally:
                    prof.callback_s[key] += clock() - t0 - (prof._published - p0)
                    prof.callback_n[key] += 1

            try:  # rclpy's own rule: a callback that takes one argument gets the message alone
                inspect.signature(callback).bind(object())

                def wrapped(msg):
                    run(msg)
            except TypeError:
                def wrapped(msg, info):
                    run(msg, info)
            return create(node, msg_type, topic, wrapped, *args, **kwargs)

        self._originals = (publish, create)
        Publisher.publish = timed_publish
        Node.create_subscription = timed_create

    def uninstall(self) -> None:
        """rclpy's own publish and create_subscription back (subscriptions made meanwhile stay timed)."""
        from rclpy.node import Node
        from rclpy.publisher import Publisher

        Publisher.publish, Node.create_subscription = self._originals

    def result(self, periods: int) -> dict:
        callbacks = sum(self.callback_s.values())
        publish = sum(self.publish_s.values())
        per = 1e3 / max(periods, 1)
        return {"periods": periods,
                "ms_per_period": {"publish": publish * per, "callbacks": callbacks * per, "polls": self.poll_s * per,
                                  "executor": (self.spin_s - callbacks - publish) * per},
                "publish_ms_per_period": {k: v * per for k, v in self.publish_s.most_common()},
                "messages_per_period": {k: v / max(periods, 1) for k, v in self.publish_n.most_common()},
                "callback_ms_per_period": {k: v * per for k, v in self.callback_s.most_common()},
                "callbacks_per_period": {k: v / max(periods, 1) for k, v in self.callback_n.most_common()},
                "executor_spins_per_period": self.spins / max(periods, 1)}


class SharedClock:
    """One /clock subscription for every node of the process that runs on /clock time (``use_sim_time``),
    instead of rclpy's one a node (six a period, each delivery, take and conversion paid in the one loop).
    Every such node's TimeSource is detached from its node (its own subscription destroyed, none made
    again), so each still turns its own clock's /clock time off and on with its own ``use_sim_time``
    and nothing else; this subscription, on the first such node, sets the /clock time of every such clock."""

    def __init__(self, nodes: list):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.time_source import CLOCK_TOPIC
        from rosgraph_msgs.msg import Clock

        timed = [n for n in nodes if n.get_parameter("use_sim_time").value]
        self.clocks = [n.get_clock() for n in timed]
        self.subscription = None
        if len(timed) < 2:
            return
        for n in timed:
            n._time_source.detach_node()  # rclpy.Node keeps its TimeSource there; rclpy has no public way to share one
        # rclpy's own TimeSource QoS for /clock
        self.subscription = timed[0].create_subscription(Clock, CLOCK_TOPIC, self.on_clock,
                                                         QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def on_clock(self, msg) -> None:
        t = Time.from_msg(msg.clock)
        for clock in self.clocks:
            clock.set_ros_time_override(t)


class Composition:
    """The nodes of one process and their loop."""

    def __init__(self, specs: list[tuple[str, str, str]], params_file: str, profile: Profile | None = None):
        self.specs = specs
        self.params_file = params_file
        self.nodes: dict[str, object] = {}
        self.kind: dict[str, str] = {}
        self.stop_signal = 0
        self.profile = profile

    def build(self) -> None:
        for key, node, namespace in self.specs:
            cli = ["--ros-args", "-r", f"__ns:={namespace}", "--params-file", self.params_file]
            try:
                self.nodes[key] = node_class(node)(cli_args=cli)
            except SystemExit as e:  # a node's refusal (bad config or parameter): its own words, named
                raise _NodeFailed(key, 2, f"refused to start: {e}") from None
            except Exception as e:  # noqa: BLE001 - as a node's own process would, with the node named
                traceback.print_exc()
                raise _NodeFailed(key, 1, f"raised {type(e).__name__} while starting: {e}") from None
            self.kind[key] = node
        self.shared_clock = SharedClock(list(self.nodes.values()))
        for key, n in self.nodes.items():
            if isinstance(n, common.GraphNode) and not n.done:
                n.warm_up()
        for n in self.nodes.values():
            if isinstance(n, common.GraphNode) and not n.done:
                n.join_graph()

    def _check(self) -> None:
        for key, n in self.nodes.items():
            if n.done and n.exit_code != 0:
                raise _NodeFailed(key, n.exit_code, "ended")

    def finished(self) -> bool:
        """The manager is done and every stepping node has followed it (an idle run never is)."""
        return all(n.done for k, n in self.nodes.items() if self.kind[k] not in LISTENERS)

    def spin(self, ex) -> None:
        """Until the run is finished, a node fails, or a signal. Per callback, as each node's own loop
        does: the nodes' polls (only those with a poll of their own, and a pending episode start),
        then the executor once for at most the shortest wait they ask for."""
        base_poll = common.GraphNode.poll
        pollers = [n for n in self.nodes.values() if type(n).poll is not base_poll]
        joined = [n for n in self.nodes.values() if isinstance(n, common.GraphNode) and type(n).poll is base_poll]
        nodes, done = list(self.nodes.values()), operator.attrgetter("done")
        spins = 0
        while not self.stop_signal:
            if any(map(done, nodes)):  # (a generator here was a few per cent of the whole process)
                self._check()
                if self.finished():
                    break
            spins += 1
            if spins % 64 == 0 and not rclpy.ok():  # an outside shutdown (the context's lock: not every callback)
                break
            if self.profile:
                self.profile.active = any(getattr(getattr(n, "schedule", None), "phase", "") == "run" for n in pollers)
            t0 = time.perf_counter() if self.profile else 0.0
            wait = 0.1
            for n in pollers:
                if not n.done:
                    w = n.poll()
                    if w is not None and w < wait:
                        wait = max(0.0, w)
            for n in joined:
                if n._pending_start is not None:
                    n.poll()
                    wait = min(wait, 0.01)
            if self.profile and self.profile.active:
                t1 = time.perf_counter()
                ex.spin_once(timeout_sec=wait)
                self.profile.poll_s += t1 - t0
                self.profile.spin_s += time.perf_counter() - t1
                self.profile.spins += 1
            else:
                ex.spin_once(timeout_sec=wait)
        self._check()

    def close(self, ex, clean: bool) -> None:
        """The recorder takes what is in flight, the others close (waiting for their readers'
        acknowledgements after a clean run or Ctrl-C, all within ACK_WAIT_S), the recorder closes the bag last."""
        order = [k for k in self.nodes if self.kind[k] not in LISTENERS] + [k for k in self.nodes if self.kind[k] in LISTENERS]
        # each node closes as its own process does after Ctrl-C (SIGINT), its wait for readers within one
        # deadline for them all (the supervisor's grace is that and a margin)
        deadline = time.monotonic() + ACK_WAIT_S
        for n in self.nodes.values():
            n.ack_deadline = deadline
            if self.stop_signal == signal.SIGINT:
                n.interrupted = not getattr(n, "done", False)
        if clean:
            for key in order:
                drain = getattr(self.nodes[key], "drain", None)
                if drain is not None:
                    drain(ex)
        first_error = None
        for key in order:
            try:
                self.nodes[key].close()
            except Exception as e:  # noqa: BLE001 - every node still closes; the first error is reported
                first_error = first_error or (key, e)
        # then destroyed, which tells the other participants they left: every node has closed first (the bag
        # is finalised), since Fast DDS 2.14 can deadlock deleting a writer while a remote participant's lease
        # runs out (apps/stack.py, EventListener.close); the supervisor then ends this process after its grace
        for key in order:
            self.nodes[key].destroy_node()
        if first_error is not None:
            raise first_error[1]


class _NodeFailed(Exception):
    def __init__(self, key: str, code: int, text: str):
        super().__init__(text)
        self.key, self.code = key, code


def serve(comp: Composition) -> int:
    """Build, spin and close ``comp`` in an initialised rclpy; the exit code (a failed node's, named on stderr)."""
    code = 0
    ex = None
    try:
        comp.build()
        ex = common.executor()
        for n in comp.nodes.values():
            ex.add_node(n)
        comp.spin(ex)
    except _NodeFailed as e:
        print(f"{FAILURE_PREFIX}{e.key} {e.args[0]} (exit code {e.code})", file=sys.stderr, flush=True)
        code = e.code
    except KeyboardInterrupt:
        pass
    except Exception as e:  # noqa: BLE001 - a callback raised: the traceback, then the node named
        traceback.print_exc()
        print(f"{FAILURE_PREFIX}{_culprit(e, comp.nodes)} raised {type(e).__name__}: {e} (exit code 1)",
              file=sys.stderr, flush=True)
        code = 1
    finally:
        if ex is not None:
            comp.close(ex, clean=code == 0)
    return code


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m robofish_ros.nodes.composed", description=__doc__.split("\n")[0])
    ap.add_argument("--node", action="append", type=_spec, required=True, metavar="KEY=NODE@NAMESPACE")
    ap.add_argument("--params-file", required=True)
    ap.add_argument("--profile", metavar="FILE", help="write where the time went (Profile) to this JSON file")
    a = ap.parse_args(argv)
    profile = None
    if a.profile:
        profile = Profile()
        profile.install()
    comp = Composition(a.node, a.params_file, profile)

    def on_signal(sig, _frame):
        comp.stop_signal = sig

    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        return serve(comp)
    finally:
        if profile is not None:
            periods = sum(getattr(getattr(n, "schedule", None), "ticks", 0) for n in comp.nodes.values())
            with open(a.profile, "w") as f:
                json.dump(profile.result(periods), f, indent=1)


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # no finalisers: what is left of rclpy goes with the process (Composition.close)
