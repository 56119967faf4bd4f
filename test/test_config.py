"""A run's settings: checks, and the command line's flags."""

from deep_learch_ros.learning.trainer import TrainConfig
import pytest


def test_invalid_settings_are_refused():
    with pytest.raises(ValueError, match='eta must be positive'):
        TrainConfig(eta=0)
    with pytest.raises(ValueError, match='model must be one of'):
        TrainConfig(model='resnet')
    with pytest.raises(ValueError, match='heading_reach must be non-negative'):
        TrainConfig(heading_reach=-1)
    with pytest.raises(ValueError, match='heading_sparsity must be non-negative'):
        TrainConfig(heading_sparsity=-0.1)
    with pytest.raises(ValueError, match='heading_lr_scale must be positive'):
        TrainConfig(heading_lr_scale=0)
    with pytest.raises(ValueError, match='unknown training settings'):
        TrainConfig.from_dict({'etaa': 1})


def test_train_flags_are_config_fields_and_paper_settings_start_from_paper():
    from dataclasses import fields

    from deep_learch_ros.cli import _train_config, build_parser
    parser = build_parser()
    base = ['train', '--data', 'x.npz', '--out', 'o']
    assert _train_config(parser.parse_args(base), 'fully_observable') == TrainConfig()
    assert _train_config(parser.parse_args(base), 'moving_object') == TrainConfig(
        heading_reach=32)
    paper = _train_config(parser.parse_args(base + ['--paper-settings', '--width', '16']),
                          'moving_object')
    assert paper == TrainConfig.paper(width=16)
    assert (paper.model, paper.upsample, paper.margin_scale, paper.augment,
            paper.lethal_occupied) == ('conv_deconv_linear', 'deconv', 1.0, False, False)
    config = _train_config(parser.parse_args(base + ['--no-augment', '--seed', '4',
                                                     '--margin-scale', '0.3']), 'fully_observable')
    assert (config.augment, config.seed, config.split_seed, config.margin_scale) == \
        (False, 4, 4, 0.3)
    help_text = parser._subparsers._group_actions[0].choices['train'].format_help()
    for f in fields(TrainConfig):
        assert '--' + f.name.replace('_', '-') in help_text
