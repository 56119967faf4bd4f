"""
Every declared parameter of every node: refused when set to a wrong type or out of range.

Through each node's real ``~/set_parameters`` service: the answer says why, and
``~/get_parameters`` still gives the old value. Then the same at start-up, for the
console scripts: a bad value on the command line ends the process with status 2 and
one line naming the parameter.
"""

from pathlib import Path
import subprocess

from deep_learch_ros.install_paths import program
from deep_learch_ros.nodes.demonstrator import Demonstrator
from deep_learch_ros.nodes.learner import LearnerNode
from deep_learch_ros.nodes.planner import PlannerNode
from deep_learch_ros.nodes.world_publisher import WorldPublisher
import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_helpers import ros_env, RosGraph

NODES = {'world_publisher': WorldPublisher, 'planner': PlannerNode,
         'demonstrator': Demonstrator, 'learner': LearnerNode}


@pytest.fixture(scope='module')
def graph():
    g = RosGraph()
    g.add(Node('param_probe', context=g.context))
    for cls in NODES.values():
        g.add(cls(context=g.context))
    yield g
    g.close()


def _wrong_type(value):
    """Return a value of another parameter type than ``value``'s."""
    if isinstance(value, str):
        return 3.5
    if isinstance(value, bool):
        return 'yes'
    return 'not a number'


def _cases():
    """(node, parameter, value, what) for every parameter the nodes declare."""
    g = RosGraph()
    cases = []
    try:
        for name, cls in NODES.items():
            node = cls(context=g.context)
            for param in sorted(node._parameters):
                value = node.get_parameter(param).value
                cases.append((name, param, _wrong_type(value), 'wrong type'))
                desc = node.describe_parameter(param)
                for r in desc.integer_range:
                    cases.append((name, param, r.from_value - 1, 'below range'))
                    cases.append((name, param, r.to_value + 1, 'above range'))
                for r in desc.floating_point_range:
                    # rclpy accepts values within a relative 1e-6 of a bound: go past it.
                    cases.append((name, param, r.from_value - max(1.0, abs(r.from_value)),
                                  'below range'))
                    cases.append((name, param, r.to_value + max(1.0, abs(r.to_value)),
                                  'above range'))
                    cases.append((name, param, float('nan'), 'nan'))
                if desc.read_only:
                    cases.append((name, param, value, 'read-only'))
            node.destroy_node()
    finally:
        g.close()
    return cases


CASES = _cases()


def _service(graph, node_name, srv_type, suffix):
    probe = graph.nodes[0]
    return probe.create_client(srv_type, f'/{node_name}/{suffix}')


@pytest.mark.parametrize('node_name, param, value, what', CASES,
                         ids=[f'{n}.{p}-{w}' for n, p, _, w in CASES])
def test_a_bad_parameter_value_is_refused_and_the_old_one_kept(graph, node_name, param,
                                                               value, what):
    get = _service(graph, node_name, GetParameters, 'get_parameters')
    before = graph.call(get, GetParameters.Request(names=[param])).values[0]
    assert before.type != ParameterType.PARAMETER_NOT_SET
    setter = _service(graph, node_name, SetParameters, 'set_parameters')
    request = SetParameters.Request(parameters=[Parameter(param, value=value)
                                                .to_parameter_msg()])
    result = graph.call(setter, request).results[0]
    assert not result.successful
    assert result.reason
    after = graph.call(get, GetParameters.Request(names=[param])).values[0]
    assert after == before


def test_every_node_declares_ranges_or_read_only_for_its_numbers():
    """A number a user may change at run time has a range the node enforces."""
    unchecked = []
    g = RosGraph()
    try:
        for name, cls in NODES.items():
            node = cls(context=g.context)
            for param in node._parameters:
                value = node.get_parameter(param).value
                desc = node.describe_parameter(param)
                if isinstance(value, (int, float)) and not isinstance(value, bool) \
                        and not (desc.read_only or desc.integer_range
                                 or desc.floating_point_range):
                    unchecked.append(f'{name}.{param}')
            node.destroy_node()
    finally:
        g.close()
    assert unchecked == []


@pytest.mark.parametrize('script, arg, message', [
    ('world_publisher', 'rate:=-1.0', 'rate'),
    ('world_publisher', 'size:=abc', 'size'),
    ('world_publisher', 'dataset:=mars', 'dataset must be one of'),
    ('planner', 'cache_size:=0', 'cache_size'),
    ('planner', 'cost_max:=-2.0', 'cost_max'),
    ('planner', 'executor:=fast', 'executor must be one of'),
    ('demonstrator', 'demos_per_scene:=0', 'demos_per_scene'),
    ('demonstrator', 'min_distance:=2.0', 'min_distance'),
    ('learner', 'width:=0', 'width must be at least 1'),
    ('learner', 'eta:=fast', 'eta'),
])
def test_a_bad_setting_at_startup_ends_the_node_with_one_line(script, arg, message):
    proc = subprocess.run([program(script), '--ros-args', '-p', arg], env=ros_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    # One line, through the ROS logger (console and log file): '[FATAL] [...] [node]: error: ...'
    assert len(lines) == 1 and 'error: ' in lines[0] and message in lines[0], lines


def test_the_parameter_file_holds_every_code_default_under_wildcard_keys(graph):
    # One home per setting: config/deep_learch.yaml repeats each node's code default
    # (the expert's block alone differs, on purpose), and its keys are wildcards, so a
    # node pushed into a namespace reads it.
    import yaml
    from deep_learch_ros.install_paths import share_file
    with open(share_file('config', 'deep_learch.yaml')) as f:
        blocks = {key: value['ros__parameters'] for key, value in yaml.safe_load(f).items()}
    assert all(key.startswith('/**') for key in blocks), list(blocks)
    nodes = {n.get_name(): n for n in graph.nodes if n.get_name() in NODES}
    builtin = {'use_sim_time', 'start_type_description_service'}      # rclpy's own
    defaults = {name: {p: node.get_parameter(p).value for p in node._parameters
                       if p not in builtin} for name, node in nodes.items()}
    shared = blocks.pop('/**')
    expert = blocks.pop('/**/expert')
    assert sorted(blocks) == sorted(f'/**/{name}' for name in NODES)
    for name, declared in defaults.items():
        in_file = dict(blocks[f'/**/{name}'])
        in_file.update({k: v for k, v in shared.items() if k in declared})
        assert in_file == declared, name
    assert set(expert) <= set(defaults['planner'])
    assert all(any(k in d for d in defaults.values()) for k in shared)


@pytest.mark.parametrize('name, text, value', [('rate', '1', 1.0), ('resolution', '2', 2.0)])
def test_a_whole_number_for_a_double_parameter_is_that_double(name, text, value):
    # `-p rate:=1` is an integer to rcl; rclpy alone refuses it and the node ends.
    g = RosGraph()
    try:
        node = WorldPublisher(context=g.context, cli_args=['--ros-args', '-p',
                                                           f'{name}:={text}'])
        assert node.get_parameter(name).value == value
        assert isinstance(node.get_parameter(name).value, float)
        node.destroy_node()
    finally:
        g.close()
    with pytest.raises(Exception):                 # not a number: still refused
        g = RosGraph()
        try:
            WorldPublisher(context=g.context, cli_args=['--ros-args', '-p', f'{name}:=abc'])
        finally:
            g.close()


def _readme_tables() -> dict:
    """Return {node: {parameter: (default as written, set at run time)}} from the README."""
    import re
    text = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
    tables = {}
    for name in NODES:
        section = re.search(rf'^### `{name}`.*?(?=^##)', text, re.S | re.M).group(0)
        rows = {}
        for line in section.splitlines():
            cells = [c.strip() for c in line.strip().strip('|').split('|')]
            if len(cells) != 3 or cells[1] not in ('yes', 'no'):
                continue
            for param, default in re.findall(r'`(\w+)` = ([^,]*)', cells[0]):
                rows[param] = (default.strip(), cells[1] == 'yes')
        tables[name] = rows
    return tables


def test_the_readme_tables_list_every_parameter_as_declared(graph):
    tables = _readme_tables()
    for node, name in zip(graph.nodes[1:], NODES):
        declared = {p for p in node._parameters
                    if p not in ('use_sim_time', 'start_type_description_service')}
        assert set(tables[name]) == declared, (name, set(tables[name]) ^ declared)
        for param, (default, at_run_time) in tables[name].items():
            value = node.get_parameter(param).value
            if name in ('planner', 'learner') and param == 'autostart':
                value = True                    # the code's default; the fixture's may differ
            assert default == ("''" if value == '' else str(value)), (name, param, default)
            assert at_run_time == (not node.describe_parameter(param).read_only), (name, param)
