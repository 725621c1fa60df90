"""Parameters from config dataclasses: specs, validation, ROS YAML files and a live rclpy node."""

import dataclasses
import itertools
import os
from dataclasses import dataclass, field

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.ros.parameter_schema import ParameterKind, config_from_values
from ar601m_grasp.ros.parameters import (
    add_validation_callback,
    declare_from_dataclass,
    load_yaml_config,
    parameter_specs,
    read_config,
    validate_parameter,
)


@dataclass(frozen=True)
class FitConfig:
    max_iterations: int = field(default=100, metadata={
        'description': 'RANSAC iterations per cylinder fit', 'range': (1, 10_000)})
    inlier_distance: float = field(default=0.002, metadata={
        'description': 'distance of an inlier from the cylinder surface [m]',
        'range': (1e-4, 0.05)})


@dataclass(frozen=True)
class SampleConfig:
    min_radius: float = field(default=0.01, metadata={
        'description': 'smallest handle radius accepted [m]', 'range': (0.002, 0.1)})
    samples: int = field(default=50, metadata={
        'description': 'neighbourhoods sampled', 'range': (1, 1000)})
    publish_markers: bool = field(default=True, metadata={'description': 'publish RViz markers'})
    method: str = field(default='ransac', metadata={
        'description': 'cylinder fitting method', 'choices': ('ransac', 'lsq')})
    crop_min: tuple[float, float, float] = field(default=(0.1, -0.6, -0.3), metadata={
        'description': 'workspace box lower corner in base_link [m]', 'range': (-2.0, 2.0)})
    weights: tuple[float, ...] = field(default=(), metadata={
        'description': 'per-object weights [1]', 'range': (0.0, None)})
    frames: tuple[str, ...] = field(default=('base_link', 'palm'), metadata={
        'description': 'frames to report'})
    fit: FitConfig = field(default_factory=FitConfig)


@dataclass(frozen=True)
class RequiredConfig:
    urdf_path: str = field(metadata={'description': 'URDF file', 'read_only': True})
    speed: float = field(default=0.5, metadata={'description': 'speed scale [1]',
                                                'range': (0.0, 1.0)})


@dataclass(frozen=True)
class BoxConfig:
    lower: float = field(default=0.0, metadata={'description': 'low end [m]', 'range': (0, 2)})
    upper: float = field(default=1.0, metadata={'description': 'high end [m]', 'range': (0, 2)})

    def __post_init__(self) -> None:
        if not self.lower < self.upper:
            raise InvalidInputError(f'lower ({self.lower}) must be less than upper '
                                    f'({self.upper})')


SAMPLE_YAML = """\
/**:
  ros__parameters:
    samples: 7
    use_sim_time: false
handle_detector:
  ros__parameters:
    min_radius: 1e-2
    method: lsq
    crop_min: [0.0, -0.5, -0.25]
    weights: [1.0, 2.5]
    fit:
      max_iterations: 25
"""


def write(tmp_path, text, name='params.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


# --- specs and values, no ROS ----------------------------------------------------------------

def test_specs_flatten_nested_configs_and_map_types():
    specs = {spec.name: spec for spec in parameter_specs(SampleConfig)}
    assert set(specs) == {'min_radius', 'samples', 'publish_markers', 'method', 'crop_min',
                          'weights', 'frames', 'fit.max_iterations', 'fit.inlier_distance'}
    assert specs['min_radius'].kind is ParameterKind.DOUBLE
    assert specs['samples'].kind is ParameterKind.INTEGER
    assert specs['publish_markers'].kind is ParameterKind.BOOL
    assert specs['crop_min'].kind is ParameterKind.DOUBLE_ARRAY and specs['crop_min'].length == 3
    assert specs['weights'].length is None
    assert specs['frames'].kind is ParameterKind.STRING_ARRAY
    assert specs['fit.max_iterations'].value_range == (1, 10_000)


def test_defaults_build_the_default_config():
    assert config_from_values(SampleConfig, {}, source='test') == SampleConfig()


@pytest.mark.parametrize(('name', 'value', 'words'), [
    ('min_radius', 0.5, ['0.5', '[0.002, 0.1]']),
    ('min_radius', 1, ['write 1.0']),
    ('min_radius', float('nan'), ['finite']),
    ('samples', True, ['INTEGER']),
    ('samples', 0, ['[1, 1000]']),
    ('method', 'hough', ["'ransac', 'lsq'"]),
    ('crop_min', [0.0, 0.0], ['exactly 3']),
    ('crop_min', [0.0, 0.0, 3.0], ['each in [-2.0, 2.0]']),
    ('weights', [1.0, -1.0], ['[0.0, inf]']),
    ('frames', ['a', 3], ['STRING_ARRAY']),
    ('publish_markers', 'yes', ['BOOL']),
])
def test_invalid_values_name_parameter_value_and_valid_range(name, value, words):
    spec = {s.name: s for s in parameter_specs(SampleConfig)}[name]
    with pytest.raises(InvalidInputError) as error:
        validate_parameter(spec, value, full_name=f'detector.{name}')
    text = str(error.value)
    assert f"'detector.{name}'" in text and repr(value) in text
    for word in words:
        assert word in text


def test_valid_edge_values_are_accepted():
    specs = {s.name: s for s in parameter_specs(SampleConfig)}
    assert validate_parameter(specs['min_radius'], 0.1, full_name='m') == 0.1
    assert validate_parameter(specs['samples'], 1, full_name='s') == 1
    assert validate_parameter(specs['crop_min'], [2.0, -2.0, 0.0], full_name='c') == \
        (2.0, -2.0, 0.0)


def _config_with(**metadata_and_type):
    annotation = metadata_and_type.pop('annotation', float)
    default = metadata_and_type.pop('default', 0.5)
    return dataclasses.make_dataclass(
        'Broken', [('value', annotation, field(default=default, metadata=metadata_and_type))],
        frozen=True)


@pytest.mark.parametrize(('broken', 'words'), [
    (_config_with(), 'description'),
    (_config_with(description='x', ragne=(0.0, 1.0)), "['ragne']"),
    (_config_with(description='x', range=(0.0, 0.1)), 'default'),
    (_config_with(description='x', range=(1.0, 0.0)), 'lo > hi'),
    (_config_with(description='x', annotation=dict, default=None), 'no ROS parameter type'),
    (_config_with(description='x', annotation=int, default=1, range=(0.0, 2.5)), 'ints'),
    (_config_with(description='x', annotation=bool, default=True, range=(1, 1)), r'\(0, 1\)'),
    (_config_with(description='x', choices=(0.25, 1)), 'choice'),
])
def test_badly_declared_configs_are_rejected(broken, words):
    with pytest.raises(InvalidInputError, match=words):
        parameter_specs(broken)


def test_bool_range_admitting_both_values_is_ignored():
    config = _config_with(description='x', annotation=bool, default=True, range=(0, 1))
    (spec,) = parameter_specs(config)
    assert spec.kind is ParameterKind.BOOL and spec.value_range is None


def test_config_cross_field_checks_run_on_every_build():
    assert config_from_values(BoxConfig, {'lower': 0.5}, source='t') == BoxConfig(lower=0.5)
    with pytest.raises(InvalidInputError, match='lower .* less than upper'):
        config_from_values(BoxConfig, {'lower': 1.5}, source='t')


# --- YAML files ------------------------------------------------------------------------------

def test_yaml_file_in_ros_format_loads(tmp_path):
    config = load_yaml_config(write(tmp_path, SAMPLE_YAML), 'handle_detector', SampleConfig)
    assert config == dataclasses.replace(
        SampleConfig(), min_radius=0.01, samples=7, method='lsq', crop_min=(0.0, -0.5, -0.25),
        weights=(1.0, 2.5), fit=FitConfig(max_iterations=25))


def test_yaml_unknown_keys_are_listed_with_valid_ones(tmp_path):
    path = write(tmp_path, SAMPLE_YAML.replace('min_radius', 'min_radus'))
    with pytest.raises(InvalidInputError) as error:
        load_yaml_config(path, 'handle_detector', SampleConfig)
    text = str(error.value)
    assert "['min_radus']" in text and "'fit.max_iterations'" in text and 'use_sim' not in text


def test_yaml_with_prefix_reads_only_its_namespace(tmp_path):
    text = 'arm_planner:\n  ros__parameters:\n    other: 3\n    fit:\n' \
           '      inlier_distance: 0.004\n'
    config = load_yaml_config(write(tmp_path, text), '/arm_planner', FitConfig, prefix='fit')
    assert config == FitConfig(inlier_distance=0.004)


@pytest.mark.parametrize(('text', 'words'), [
    ('handle_detector:\n  ros__parameters:\n    min_radius: 1\n', 'write 1.0'),
    ('handle_detector:\n  ros__parameters:\n    samples: 5000\n', '[1, 1000]'),
    ('other_node:\n  ros__parameters:\n    samples: 5\n', "entries: ['other_node']"),
    ('handle_detector:\n  samples: 5\n', 'ros__parameters'),
    ('handle_detector: [\n', 'cannot read'),
])
def test_yaml_errors(tmp_path, text, words):
    with pytest.raises(InvalidInputError, match=words.replace('[', r'\[')):
        load_yaml_config(write(tmp_path, text), 'handle_detector', SampleConfig)


def test_yaml_required_field_missing_is_an_error(tmp_path):
    path = write(tmp_path, 'n:\n  ros__parameters:\n    speed: 0.25\n')
    with pytest.raises(InvalidInputError, match="'urdf_path' has no default"):
        load_yaml_config(path, 'n', RequiredConfig)


# --- a live node -----------------------------------------------------------------------------

@pytest.fixture(scope='module')
def context():
    """A context of our own, on a domain of our own, with discovery kept on this machine."""
    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = Context()
    rclpy.init(context=ctx, domain_id=os.getpid() % 200 + 20)
    yield ctx
    rclpy.shutdown(context=ctx)
    if saved is None:
        del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
    else:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved


@pytest.fixture
def make_node(context):
    nodes = []
    counter = itertools.count()

    def make(name=None, **kwargs):
        node = Node(name or f'param_test_{next(counter)}', context=context,
                    start_parameter_services=False, enable_rosout=False, **kwargs)
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()


def test_defaults_are_declared_with_descriptors(make_node):
    node = make_node()
    assert declare_from_dataclass(node, SampleConfig, prefix='detector') == SampleConfig()
    radius = node.describe_parameter('detector.min_radius')
    assert radius.type == ParameterType.PARAMETER_DOUBLE
    assert radius.description == 'smallest handle radius accepted [m]'
    assert (radius.floating_point_range[0].from_value,
            radius.floating_point_range[0].to_value) == (0.002, 0.1)
    assert radius.read_only is False
    samples = node.describe_parameter('detector.samples')
    assert (samples.integer_range[0].from_value, samples.integer_range[0].to_value) == (1, 1000)
    assert "'ransac', 'lsq'" in node.describe_parameter('detector.method').additional_constraints
    weights = node.describe_parameter('detector.weights')
    assert weights.type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert 'each in [0.0, inf]' in weights.additional_constraints
    assert node.describe_parameter('detector.fit.max_iterations').integer_range[0].to_value == \
        10_000


def test_overrides_are_read(make_node):
    node = make_node(parameter_overrides=[
        Parameter('min_radius', value=0.05), Parameter('fit.max_iterations', value=9),
        Parameter('weights', value=[0.5]), Parameter('frames', value=['world'])])
    config = declare_from_dataclass(node, SampleConfig)
    assert config == dataclasses.replace(SampleConfig(), min_radius=0.05, weights=(0.5,),
                                         frames=('world',), fit=FitConfig(max_iterations=9))


def test_same_yaml_gives_same_config_in_node_and_without_ros(make_node, tmp_path):
    path = write(tmp_path, SAMPLE_YAML)
    node = make_node('handle_detector', cli_args=['--ros-args', '--params-file', str(path)])
    from_node = declare_from_dataclass(node, SampleConfig)
    assert from_node == load_yaml_config(path, 'handle_detector', SampleConfig)
    assert from_node.min_radius == 0.01 and from_node.samples == 7


@pytest.mark.parametrize(('override', 'words'), [
    (Parameter('min_radius', value=0.5), ['min_radius', '(0.5)', '[0.002, 0.1]']),
    (Parameter('min_radius', value=1), ['min_radius', 'INTEGER', 'write 1.0']),
    (Parameter('method', value='hough'), ['method', 'hough', "'ransac', 'lsq'"]),
    (Parameter('crop_min', value=[0.0, 0.0, 5.0]), ['crop_min', '5.0', '[-2.0, 2.0]']),
    (Parameter('fit.max_iterations', value=0), ['fit.max_iterations', '[1, 10000]']),
])
def test_invalid_overrides_are_rejected(make_node, override, words):
    node = make_node(parameter_overrides=[override])
    with pytest.raises(InvalidInputError) as error:
        declare_from_dataclass(node, SampleConfig)
    for word in words:
        assert word in str(error.value)


def test_runtime_updates_are_checked(make_node):
    node = make_node()
    declare_from_dataclass(node, SampleConfig, prefix='detector')
    results = node.set_parameters([Parameter('detector.min_radius', value=0.5)])
    assert not results[0].successful and 'detector.min_radius' in results[0].reason
    for parameter, words in [
            (Parameter('detector.method', value='hough'), "'ransac', 'lsq'"),
            (Parameter('detector.crop_min', value=[0.0, 3.0, 0.0]), '[-2.0, 2.0]'),
            (Parameter('detector.weights', value=[-1.0]), '[0.0, inf]'),
            (Parameter('detector.frames', Parameter.Type.STRING_ARRAY, []), None)]:
        result = node.set_parameters([parameter])[0]
        if words is None:
            assert result.successful, result.reason
        else:
            assert not result.successful and words in result.reason and \
                parameter.name in result.reason
    assert node.set_parameters([Parameter('detector.samples', value=99)])[0].successful
    node.declare_parameter('unrelated', 5.0)  # outside the config: not ours to judge
    assert node.set_parameters([Parameter('unrelated', value=-1e9)])[0].successful
    config = read_config(node, SampleConfig, prefix='detector')
    assert config == dataclasses.replace(SampleConfig(), samples=99, frames=())


def test_runtime_updates_keep_cross_field_checks(make_node):
    node = make_node()
    declare_from_dataclass(node, BoxConfig, prefix='box')
    result = node.set_parameters([Parameter('box.lower', value=1.5)])[0]
    assert not result.successful and 'must be less than upper' in result.reason
    together = node.set_parameters_atomically([Parameter('box.upper', value=2.0),
                                               Parameter('box.lower', value=1.5)])
    assert together.successful
    assert read_config(node, BoxConfig, prefix='box') == BoxConfig(lower=1.5, upper=2.0)


def test_callback_can_be_installed_on_its_own(make_node):
    node = make_node()
    declare_from_dataclass(node, FitConfig, reject_invalid_updates=False)
    handle = add_validation_callback(node, FitConfig)
    assert node.set_parameters([Parameter('inlier_distance', value=0.01)])[0].successful
    node.remove_on_set_parameters_callback(handle)
    assert read_config(node, FitConfig).inlier_distance == 0.01


def test_required_parameter_must_be_given(make_node):
    with pytest.raises(InvalidInputError, match="'urdf_path' has no default"):
        declare_from_dataclass(make_node(), RequiredConfig)
    node = make_node(parameter_overrides=[Parameter('urdf_path', value='/tmp/arm.urdf')])
    assert declare_from_dataclass(node, RequiredConfig).urdf_path == '/tmp/arm.urdf'
    assert node.describe_parameter('urdf_path').read_only is True
