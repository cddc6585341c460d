"""``ros2 node list | info``."""

import sys
from dataclasses import dataclass

from robofish_ros.ros2cli.direct import (DISCOVERY_PATIENCE, ENDPOINT_SETTLE, DirectNode,
                                        add_spin_time_argument)

HIDDEN_PREFIX = "_"  # rclpy.node.HIDDEN_NODE_PREFIX


@dataclass(frozen=True, order=True)
class NodeName:
    full_name: str
    name: str
    namespace: str


def get_node_names(node, include_hidden=False):
    """The graph's nodes as NodeName, ``/namespace/name``; hidden ones (``_name``) left out."""
    out = []
    for name, namespace in node.get_node_names_and_namespaces():
        if not name or (not include_hidden and name.startswith(HIDDEN_PREFIX)):
            continue
        full = namespace + ("" if namespace.endswith("/") else "/") + name
        out.append(NodeName(full, name, namespace))
    return out


def absolute_node_name(name):
    return name if name.startswith("/") else "/" + name


def split_node_name(full_name):
    namespace, name = absolute_node_name(full_name).rsplit("/", 1)
    return name, namespace or "/"


def add_parser(commands):
    parser = commands.add_parser("node", help="Various node related sub-commands",
                                 description="Various node related sub-commands")
    parser.set_defaults(func=lambda args: parser.print_help() or 0)
    verbs = parser.add_subparsers(title="Commands", dest="_verb",
                                  metavar="Call `ros2 node <command> -h` for more detailed usage.")

    p = verbs.add_parser("list", help="Output a list of available nodes")
    add_spin_time_argument(p)
    p.add_argument("-a", "--all", action="store_true", help="Display all nodes even hidden ones")
    p.add_argument("-c", "--count-nodes", action="store_true",
                   help="Only display the number of nodes discovered")
    p.set_defaults(func=list_main)

    p = verbs.add_parser("info", help="Output information about a node")
    add_spin_time_argument(p)
    p.add_argument("node_name", help="Fully qualified node name to request information with")
    p.add_argument("--include-hidden", action="store_true",
                   help="Display hidden topics, services, and actions as well")
    p.set_defaults(func=info_main)


def list_main(args):
    with DirectNode(0.0) as direct:
        direct.discover(args.spin_time)
        names = get_node_names(direct.node, include_hidden=args.all)
    if args.count_nodes:
        print(len(names))
    elif names:
        full = sorted(n.full_name for n in names)
        if len(set(full)) < len(full):
            print("WARNING: Be aware that there are nodes in the graph that share an exact name, "
                  "which can have unintended side effects.", file=sys.stderr)
        print(*full, sep="\n")
    return 0


def _hidden(name):
    return any(part.startswith(HIDDEN_PREFIX) for part in name.split("/"))


def info_main(args):
    full = absolute_node_name(args.node_name)
    with DirectNode(args.spin_time) as direct:
        node = direct.node

        def find():
            return [n for n in get_node_names(node, include_hidden=True) if n.full_name == full]

        if not find() and direct.wait_for(find, DISCOVERY_PATIENCE - args.spin_time):
            direct.spin(ENDPOINT_SETTLE)
        matches = find()
        if not matches:
            return f"Unable to find node '{args.node_name}'"
        if len(matches) > 1:
            print(f'There are {len(matches)} nodes in the graph with the exact name "{full}". '
                  "You are seeing information about only one of them.", file=sys.stderr)
        name, namespace = split_node_name(full)
        sections = [
            ("Subscribers", node.get_subscriber_names_and_types_by_node),
            ("Publishers", node.get_publisher_names_and_types_by_node),
            ("Service Servers", node.get_service_names_and_types_by_node),
            ("Service Clients", node.get_client_names_and_types_by_node),
        ]
        print(full)
        for title, getter in sections:
            print(f"  {title}:")
            for topic, types in getter(name, namespace):
                if args.include_hidden or not _hidden(topic):
                    print(f"    {topic}: {', '.join(types)}")
        from rclpy.action import (get_action_client_names_and_types_by_node,
                                  get_action_server_names_and_types_by_node)

        for title, getter in (("Action Servers", get_action_server_names_and_types_by_node),
                              ("Action Clients", get_action_client_names_and_types_by_node)):
            print(f"  {title}:")
            for action, types in getter(node, name, namespace):
                if args.include_hidden or not _hidden(action):
                    print(f"    {action}: {', '.join(types)}")
    return 0
