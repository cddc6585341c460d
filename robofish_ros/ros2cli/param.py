"""``ros2 param list | get | set | describe`` through the rcl_interfaces parameter services."""

import re
import sys

from robofish_ros.ros2cli.direct import DEFAULT_SPIN_TIME, DISCOVERY_PATIENCE, DirectNode
from robofish_ros.ros2cli.node import absolute_node_name, get_node_names

SERVICE_TIMEOUT = 5.0


def add_parser(commands):
    parser = commands.add_parser("param", help="Various param related sub-commands",
                                 description="Various param related sub-commands")
    parser.set_defaults(func=lambda args: parser.print_help() or 0)
    verbs = parser.add_subparsers(title="Commands", dest="_verb",
                                  metavar="Call `ros2 param <command> -h` for more detailed usage.")

    p = verbs.add_parser("list", help="Output a list of available parameters")
    _common(p)
    p.add_argument("node_name", nargs="?", help="Name of the ROS node")
    p.add_argument("--filter", help="Only parameters matching the regex expression are shown")
    p.add_argument("--param-prefixes", nargs="+", default=[],
                   help="Only list parameters with the provided prefixes")
    p.add_argument("--param-type", action="store_true",
                   help="Print parameter types with parameter names")
    p.set_defaults(func=list_main)

    p = verbs.add_parser("get", help="Get parameter")
    _common(p)
    p.add_argument("node_name", help="Name of the ROS node")
    p.add_argument("parameter_name", help="Name of the parameter")
    p.add_argument("--hide-type", action="store_true", help="Hide the type information")
    p.set_defaults(func=get_main)

    p = verbs.add_parser("set", help="Set parameter")
    _common(p)
    p.add_argument("node_name", help="Name of the ROS node")
    p.add_argument("parameter_name", help="Name of the parameter")
    p.add_argument("value", help="Value of the parameter (YAML: 3, 3.0, true, '[1, 2]', text)")
    p.set_defaults(func=set_main)

    p = verbs.add_parser("describe", help="Show descriptive information about declared parameters")
    _common(p)
    p.add_argument("node_name", help="Name of the ROS node")
    p.add_argument("parameter_names", nargs="+", help="Names of the parameters")
    p.set_defaults(func=describe_main)


def _common(p):
    p.add_argument("--no-daemon", action="store_true",
                   help="accepted for compatibility: there is no daemon here")
    p.add_argument("--include-hidden-nodes", action="store_true",
                   help="Consider hidden nodes as well")
    p.add_argument("--timeout", metavar="N", type=float, default=DISCOVERY_PATIENCE,
                   help="Wait for N seconds until node becomes available (default %(default)s sec)")


# --------------------------------------------------------------------------------------------
# service calls
# --------------------------------------------------------------------------------------------
def _client(node, node_name):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, node_name)
    if not client.wait_for_services(timeout_sec=SERVICE_TIMEOUT):
        raise RuntimeError("Wait for service timed out waiting for parameter services for node "
                           f"{node_name}")
    return client


def _call(node, node_name, future):
    import rclpy

    rclpy.spin_until_future_complete(node, future)
    response = future.result()
    if response is None:
        raise RuntimeError(f"Exception while calling service of node '{node_name}': "
                           f"{future.exception()}")
    return response


def _wait_for_node(direct, args):
    """The absolute node name once it is in the graph, None after ``--timeout`` seconds."""
    full = absolute_node_name(args.node_name)

    def present():
        names = get_node_names(direct.node, include_hidden=args.include_hidden_nodes)
        return full in {n.full_name for n in names}

    return full if direct.wait_for(present, args.timeout) else None


_TYPE_NAMES = {1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array",
               6: "boolean array", 7: "integer array", 8: "double array", 9: "string array",
               0: "not set"}


def _label_and_value(pvalue):
    """ros2cli's ``<Type> value is:`` label and the printable value of a ParameterValue."""
    from rcl_interfaces.msg import ParameterType as T

    table = {
        T.PARAMETER_BOOL: ("Boolean value is:", lambda v: v.bool_value),
        T.PARAMETER_INTEGER: ("Integer value is:", lambda v: v.integer_value),
        T.PARAMETER_DOUBLE: ("Double value is:", lambda v: v.double_value),
        T.PARAMETER_STRING: ("String value is:", lambda v: v.string_value),
        T.PARAMETER_BYTE_ARRAY: ("Byte values are:", lambda v: list(v.byte_array_value)),
        T.PARAMETER_BOOL_ARRAY: ("Boolean values are:", lambda v: list(v.bool_array_value)),
        T.PARAMETER_INTEGER_ARRAY: ("Integer values are:", lambda v: list(v.integer_array_value)),
        T.PARAMETER_DOUBLE_ARRAY: ("Double values are:", lambda v: list(v.double_array_value)),
        T.PARAMETER_STRING_ARRAY: ("String values are:", lambda v: list(v.string_array_value)),
    }
    if pvalue.type == T.PARAMETER_NOT_SET:
        return "Parameter not set.", None
    if pvalue.type not in table:
        raise RuntimeError(f"Unknown parameter type '{pvalue.type}'")
    label, get = table[pvalue.type]
    return label, get(pvalue)


# --------------------------------------------------------------------------------------------
# verbs
# --------------------------------------------------------------------------------------------
def list_main(args):
    regex = re.compile(args.filter) if args.filter else None
    with DirectNode(0.0) as direct:
        if args.node_name:
            full = _wait_for_node(direct, args)
            if full is None:
                return "Node not found"
            targets = [full]
        else:
            direct.discover(DEFAULT_SPIN_TIME)
            targets = sorted(n.full_name for n in get_node_names(
                direct.node, include_hidden=args.include_hidden_nodes))
        for full in targets:
            try:
                client = _client(direct.node, full)
            except RuntimeError:
                print(f"Wait for service timed out waiting for parameter services for node {full}")
                continue
            try:
                names = sorted(_call(direct.node, full,
                                     client.list_parameters(args.param_prefixes)).result.names)
            except RuntimeError as e:
                print(e, file=sys.stderr)
                continue
            if regex is not None:
                names = [n for n in names if regex.match(n)]
            if not args.node_name and names:
                print(f"{full}:")
            types = {}
            if args.param_type and names:
                response = _call(direct.node, full, client.describe_parameters(names))
                types = {d.name: _TYPE_NAMES.get(d.type, str(d.type)) for d in response.descriptors}
            for name in names:
                print(f"  {name} (type: {types[name]})" if args.param_type else f"  {name}")
    return 0


def get_main(args):
    with DirectNode(0.0) as direct:
        full = _wait_for_node(direct, args)
        if full is None:
            return "Node not found"
        client = _client(direct.node, full)
        response = _call(direct.node, full, client.get_parameters([args.parameter_name]))
    if not response.values:
        return "Parameter not set"
    label, value = _label_and_value(response.values[0])
    if args.hide_type:
        print(value)
    elif value is None:
        print(label)
    else:
        print(label, value)
    return 0


def set_main(args):
    from rcl_interfaces.msg import Parameter
    from rclpy.parameter import get_parameter_value

    with DirectNode(0.0) as direct:
        full = _wait_for_node(direct, args)
        if full is None:
            return "Node not found"
        client = _client(direct.node, full)
        parameter = Parameter(name=args.parameter_name,
                              value=get_parameter_value(string_value=args.value))
        response = _call(direct.node, full, client.set_parameters([parameter]))
    result = response.results[0]
    if result.successful:
        print("Set parameter successful" + (": " + result.reason if result.reason else ""))
        return 0
    print("Setting parameter failed" + (": " + result.reason if result.reason else ""),
          file=sys.stderr)
    return 1


def describe_main(args):
    with DirectNode(0.0) as direct:
        full = _wait_for_node(direct, args)
        if full is None:
            return "Node not found"
        client = _client(direct.node, full)
        response = _call(direct.node, full, client.describe_parameters(args.parameter_names))
    for d in response.descriptors:
        print(f"Parameter name: {d.name}")
        print(f"  Type: {_TYPE_NAMES.get(d.type, d.type)}")
        if d.description:
            print(f"  Description: {d.description}")
        if d.additional_constraints:
            print(f"  Constraints: {d.additional_constraints}")
        if d.read_only:
            print("  Read only: true")
        for r in d.floating_point_range:
            print(f"  Min value: {r.from_value}\n  Max value: {r.to_value}\n  Step: {r.step}")
        for r in d.integer_range:
            print(f"  Min value: {r.from_value}\n  Max value: {r.to_value}\n  Step: {r.step}")
    return 0
