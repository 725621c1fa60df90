"""HandleDetectorConfig: every field described and ranged, validated, and mirrored one to one
in config/handle_detector.yaml (ROS 2 format)."""

import dataclasses
from pathlib import Path

import pytest
import yaml

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.perception import HandleDetectorConfig, parameter_descriptions

YAML_PATH = Path(__file__).resolve().parent.parent / 'config' / 'handle_detector.yaml'
FIELDS = dataclasses.fields(HandleDetectorConfig)


def _yaml_parameters() -> dict:
    document = yaml.safe_load(YAML_PATH.read_text())
    assert list(document) == ['/**']
    assert list(document['/**']) == ['ros__parameters']
    return document['/**']['ros__parameters']


def test_yaml_has_exactly_the_dataclass_fields():
    names = {item.name for item in FIELDS}
    params = _yaml_parameters()
    assert set(params) - names == set(), 'YAML parameters without a dataclass field'
    assert names - set(params) == set(), 'dataclass fields missing from the YAML'


def test_yaml_values_are_the_defaults_and_build_a_config():
    params = _yaml_parameters()
    defaults = HandleDetectorConfig()
    for item in FIELDS:
        value = params[item.name]
        assert value == getattr(defaults, item.name), item.name
        assert type(value) is type(getattr(defaults, item.name)), item.name
    assert HandleDetectorConfig(**params) == defaults


def test_every_field_has_a_description_and_a_range_holding_its_default():
    defaults = HandleDetectorConfig()
    for item in FIELDS:
        description = item.metadata['description']
        lo, hi = item.metadata['range']
        assert isinstance(description, str) and len(description) > 10, item.name
        assert lo <= getattr(defaults, item.name) <= hi, item.name
    assert set(parameter_descriptions()) == {item.name for item in FIELDS}


@pytest.mark.parametrize('item', [f for f in FIELDS if f.type in ('float', 'int')],
                         ids=lambda f: f.name)
def test_values_outside_the_range_are_rejected_with_the_range(item):
    lo, hi = item.metadata['range']
    too_big = hi + 1 if item.type == 'int' else hi * 1.5 + 1.0
    with pytest.raises(InvalidInputError, match=item.name):
        HandleDetectorConfig(**{item.name: too_big})


def test_wrong_types_and_inverted_intervals_are_rejected():
    with pytest.raises(InvalidInputError, match='num_samples'):
        HandleDetectorConfig(num_samples=100.5)
    with pytest.raises(InvalidInputError, match='box_enabled'):
        HandleDetectorConfig(box_enabled=1)
    with pytest.raises(InvalidInputError, match='voxel_size'):
        HandleDetectorConfig(voxel_size=float('nan'))
    with pytest.raises(InvalidInputError, match='target_radius_min'):
        HandleDetectorConfig(target_radius_min=0.04, target_radius_max=0.03)
    with pytest.raises(InvalidInputError, match='workspace_x_min'):
        HandleDetectorConfig(workspace_x_min=1.0, workspace_x_max=0.5)


def test_config_is_frozen():
    config = HandleDetectorConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.voxel_size = 0.01  # type: ignore[misc]


def test_target_radius_covers_the_test_objects():
    config = HandleDetectorConfig()
    # The ladle's handle (r 0.009), the cup (r 0.025-0.0375), the bottle (r 0.0325).
    for radius in (0.009, 0.025, 0.0325, 0.0375):
        assert config.target_radius_min <= radius <= config.target_radius_max
